"""stlkit: signal temporal logic for traffic rules.

The core (`parse_formula`, `compile_formula`, `robustness`) knows nothing of traffic; the traffic
world (`load_rules`, `check`, the highD readers) builds on it. Importing stlkit loads neither
torch nor matplotlib.
"""

__version__ = "0.2.0"

from stlkit.errors import (
    DataError,
    RuleBookError,
    StlError,
    StlNameError,
    StlSyntaxError,
    StlTypeError,
    TraceError,
    UsageError,
)
from stlkit.lang.compile import Evaluator, compile_formula, robustness
from stlkit.lang.parser import parse_declarations, parse_formula
from stlkit.lang.registry import PredicateSpec, Registry, SignalSpec, Trace
from stlkit.lang.syntax import unparse

__all__ = [
    "parse_formula", "parse_declarations", "unparse", "compile_formula", "robustness", "Evaluator",
    "Registry", "PredicateSpec", "SignalSpec", "Trace", "load_rules", "check", "results_frame", "Monitor",
    "Fleet", "__version__",
    "StlError", "StlSyntaxError", "StlNameError", "StlTypeError", "RuleBookError", "TraceError", "DataError",
    "UsageError",
]


def __getattr__(name):
    # The rule book and the traffic monitor import the traffic world; load them on first use.
    if name == "load_rules":
        from stlkit.traffic.rulefiles import load_rules

        return load_rules
    if name == "check":
        from stlkit.traffic.monitor import check

        return check
    if name == "Monitor":
        from stlkit.traffic.online import Monitor

        return Monitor
    if name == "Fleet":
        from stlkit.traffic.fleet import Fleet

        return Fleet
    if name == "results_frame":
        from stlkit.traffic.report import results_frame

        return results_frame
    raise AttributeError(f"module 'stlkit' has no attribute {name!r}")
