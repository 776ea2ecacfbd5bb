"""`stlkit train --rule R_I6 --steps 20000 --out runs/i6`: train the critic of one rule.

The options are the fields of `learning.train.Args`, and their help is the fields' docstrings.
They are read from the trainer's source rather than imported, because importing the trainer
imports torch and `stlkit --help` should answer at once.
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

HELP = "train the critic of one rule: the planner drives, the critic learns V(s) from rule-robustness rewards"

_TYPES = {"int": int, "float": float, "str": str, "Path": str, "Path | None": str}


def fields() -> list[tuple[str, str, object, str]]:
    """(name, annotation, default, docstring) of every field of `learning.train.Args`, in order."""
    source = Path(importlib.util.find_spec("learning.train").origin).read_text()
    cls = next(n for n in ast.parse(source).body if isinstance(n, ast.ClassDef) and n.name == "Args")
    out = []
    for node, doc in zip(cls.body, cls.body[1:] + [None]):
        if not isinstance(node, ast.AnnAssign):
            continue
        default = node.value
        if isinstance(default, ast.Call):  # Path("...")
            default = default.args[0]
        text = doc.value.value if isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant) else ""
        out.append((node.target.id, ast.unparse(node.annotation), ast.literal_eval(default), " ".join(text.split())))
    return out


def add_arguments(p) -> None:
    for name, annotation, default, doc in fields():
        flag = "--" + name.replace("_", "-")
        if annotation == "bool":
            p.add_argument(flag, dest=name, action="store_true", help=doc)
        else:
            metavar = "DIR" if "Path" in annotation else {"seed": "S", "rule": "RULE"}.get(
                name, "N" if annotation == "int" else "X")
            shown = "" if default is None else f" (default: {default})"
            p.add_argument(flag, dest=name, type=_TYPES[annotation], default=default, metavar=metavar,
                           help=doc.replace("%", "%%") + shown)


def run(args) -> int:
    values = {name: getattr(args, name) for name, *_ in fields()}
    from learning.train import Args, read_metrics, train

    run_dir = train(Args(**values))
    rows = read_metrics(run_dir / "metrics.csv")
    last = rows[-1] if rows else {}
    number = lambda key: float(last.get(key) or "nan")  # noqa: E731
    print(f"{run_dir}: {last.get('step', 0)} steps; explained variance {number('explained_variance'):.3f}, "
          f"episode reward mean {number('episode_reward_mean'):.1f}")
    print(f"  critic: {run_dir / 'critic.pt'}; curves: {run_dir / 'curves.png'}")
    return 0
