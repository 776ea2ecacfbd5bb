"""The traffic rules as rule files: the built-in ones, read with the traffic predicates and signals."""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Iterable, Sequence

from stlkit.lang import program
from stlkit.lang.program import RuleSet
from stlkit.lang.registry import Registry

__all__ = ["load_rules", "builtin_rules_dir", "builtin_params"]


def builtin_rules_dir() -> Path:
    """The folder of the built-in rule files (the package `stlkit.rules`)."""
    from importlib.resources import files

    return Path(str(files("stlkit.rules")))


@cache
def builtin_params() -> dict[str, float]:
    """Every param of the built-in rule files in SI units: the one place the rules' numbers are
    written. The predicates take their defaults from here, the generator its traffic speeds."""
    from stlkit.lang import syntax as s
    from stlkit.lang.parser import parse_declarations

    out = {}
    for path in sorted(builtin_rules_dir().glob("*.stl")):
        for decl in parse_declarations(path.read_text(encoding="utf-8"), file=str(path)):
            if isinstance(decl, s.Param):
                out[decl.name] = decl.si
    return out


def load_rules(path: str | Path | Sequence[str | Path] | None = None, registry: Registry | None = None,
               signals: Iterable[str] | None = None) -> RuleSet:
    """Read and check a rule file, a folder of them, or several of either; the built-in interstate
    rules by default (`builtin_rules_dir()` names them, to combine them with rules of your own).

    With no registry given, the traffic predicates and signals are used. `signals` names the
    input's own columns, which rules may read as signals too (`stlkit.traffic.recordings.input_signals`).
    """
    from stlkit.traffic.predicates import REGISTRY

    return program.load_rules(builtin_rules_dir() if path is None else path,
                              REGISTRY if registry is None else registry, signals)
