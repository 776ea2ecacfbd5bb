"""The traffic rules as rule files: the built-in ones, read with the traffic predicates and signals."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

from stlkit.lang import program
from stlkit.lang.program import RuleSet
from stlkit.lang.registry import Registry

__all__ = ["load_rules", "builtin_rules_dir"]


def builtin_rules_dir() -> Path:
    """The folder of the built-in rule files (the package `stlkit.rules`)."""
    from importlib.resources import files

    return Path(str(files("stlkit.rules")))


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
