"""How far a formula looks: the samples before and after t that its robustness at t reads.

A planner evaluating candidates needs only the past reach of executed history; an online monitor
keeps only past + future reach samples of state and knows a value once its future reach has
passed. Defs are followed into their bodies. A future window G[a, b] moves its child's past reach
a samples back towards t, so only the past operators H, O, S and P add to the past reach, and
only G, F, U and X to the future reach.
"""

from __future__ import annotations

import math

from stlkit.lang import syntax as s
from stlkit.lang.compile import Env, samples
from stlkit.lang.semantics import Names

__all__ = ["past_reach", "future_reach", "shares_history", "unbounded_past_looking_ahead"]


#: The temporal operators that look one way, by kind: windows, the binary one, the one-sample step.
_PAST = ((s.Historically, s.Once), s.Since, s.Previous)
_FUTURE = ((s.Always, s.Eventually), s.Until, s.Next)


def past_reach(f: s.Formula, dt: float, names: Names, running: bool = False) -> float:
    """How many samples before t the robustness of `f` at t depends on; math.inf when unbounded.

    running: the samples an online monitor must keep when unbounded `O`, `H` and `S` keep a
    running value (`stlkit.lang.running`): such a window adds only what its operands reach.
    """
    return _reach(f, dt, names, _PAST, _FUTURE, running)


def future_reach(f: s.Formula, dt: float, names: Names) -> float:
    """How many samples after t the robustness of `f` at t depends on; math.inf when unbounded."""
    return _reach(f, dt, names, _FUTURE, _PAST)


def _reach(f: s.Formula, dt: float, names: Names, ahead: tuple, behind: tuple, running: bool = False) -> float:
    """The reach of `f` in the direction of the operators `ahead`: they add their window to it, the
    operators `behind` move their operand's reach back towards t by their window's near end
    (`running`: see `past_reach`)."""
    env = Env(names, float(dt), {})  # the compiler's own conversion of bounds into samples
    windows, binary, step = ahead
    back_windows, back_binary, back_step = behind

    def reach(node) -> float:
        if isinstance(node, windows):
            hi = samples(node, node.hi, env)
            if hi is None:
                return reach(node.child) if running else math.inf
            return hi + reach(node.child)
        if isinstance(node, binary):
            hi = samples(node, node.hi, env)
            if hi is None:
                return max(reach(node.left), reach(node.right)) if running else math.inf
            return hi + max(reach(node.left), reach(node.right))
        if isinstance(node, step):
            return 1 + reach(node.child)
        if isinstance(node, back_windows):
            return max(0.0, reach(node.child) - samples(node, node.lo, env))
        if isinstance(node, back_binary):
            return max(reach(node.left), max(0.0, reach(node.right) - samples(node, node.lo, env)))
        if isinstance(node, back_step):
            return max(0.0, reach(node.child) - 1)
        match node:
            case s.Call() if node.name in names.defs:
                return reach(names.defs[node.name].body)
            case s.Not() | s.Forall() | s.Exists():
                return reach(node.child if isinstance(node, s.Not) else node.body)
            case s.And() | s.Or() | s.Implies() | s.Iff():
                return max(reach(node.left), reach(node.right))
        return 0.0

    return reach(f)


def shares_history(f: s.Formula, dt: float, names: Names) -> bool:
    """Whether the executed history can be evaluated once for a batch of continuations
    (`Evaluator.__call__(trace, history)`): true where no past operator's operand looks into the
    future, so that its values over the history do not depend on what follows it."""
    def operands(node) -> list:
        if isinstance(node, s.Call) and node.name in names.defs:
            return [names.defs[node.name].body]
        return [getattr(node, k) for k in ("child", "left", "right", "body") if isinstance(getattr(node, k, None),
                                                                                         s.Formula)]

    def ok(node) -> bool:
        if isinstance(node, (s.Historically, s.Once, s.Since, s.Previous)):
            if any(future_reach(o, dt, names) > 0 for o in operands(node)):
                return False
        return all(ok(o) for o in operands(node))

    return ok(f)


def unbounded_past_looking_ahead(f: s.Formula, dt: float, names: Names) -> s.Formula | None:
    """The first unbounded `O`, `H` or `S` whose operand looks into the future: its running value
    would need operand values that are not final yet. None when there is none."""
    def operands(node) -> list:
        if isinstance(node, s.Call) and node.name in names.defs:
            return [names.defs[node.name].body]
        return [getattr(node, k) for k in ("child", "left", "right", "body") if isinstance(getattr(node, k, None),
                                                                                         s.Formula)]

    def find(node):
        if isinstance(node, (s.Historically, s.Once, s.Since)) and math.isinf(bound_seconds(node)) \
                and any(future_reach(o, dt, names) > 0 for o in operands(node)):
            return node
        for o in operands(node):
            hit = find(o)
            if hit is not None:
                return hit
        return None

    def bound_seconds(node) -> float:
        hi = samples(node, node.hi, Env(names, float(dt), {}))
        return math.inf if hi is None else float(hi)

    return find(f)
