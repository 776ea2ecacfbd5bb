"""The rule language: syntax, parser, checks, compiler to vectorised robustness, rule files.

It knows nothing of traffic: signals are named arrays, predicates come from a `Registry` that a
world fills. Open `syntax.py` and `stl.lark` to change the language, `semantics.py` for a check,
`compile.py` and `windows.py` for the evaluator, `program.py` for rule files.
"""
