"""Check every vehicle of a scenario against the rules: verdicts, traces and explanations.

A rule `G(body)` is judged by the robustness of its body at each of the ego's frames (the trace);
its robustness is the minimum of that trace. A rule of any other form is judged the same way,
with the whole formula as its body: at each frame, and by the minimum. A rule made only of the built-in traffic predicates is
clipped to [-1, 1], their common scale; a rule with comparisons of its own is reported in the SI
units of its margins, unclipped (docs/language.md).

The end of the ego's track cuts off future windows. `finite="weak"` judges them on what was
observed, and calls an ego whose only violations would vanish if every cut-off obligation were
met `inconclusive`; `finite="strong"` counts every cut-off obligation as broken.

The explanation of the worst frame names the vehicle that decided the rule's outer quantifier
there, the value of every atom of the rule's body for that vehicle (both sides of a comparison),
and the atom that decided the robustness.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

from stlkit.errors import UsageError
from stlkit.lang import syntax as s
from stlkit.lang.compile import OBSERVED, SATISFIED, VIOLATED, compile_open
from stlkit.lang.program import RuleSet, judged_body
from stlkit.lang.semantics import suggest
from stlkit.traffic.ego_batches import Rows, batchable, batches, ego_batch, quantified_reach, vehicle_axes
from stlkit.traffic.recordings import frame0
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.shared import SharedQuantifiers
from stlkit.traffic.traces import EgoTrace, ego_trace, rotated_boxes
from stlkit.traffic.world import Scenario

__all__ = ["SATISFIED_", "VIOLATED_", "INCONCLUSIVE", "FINITE", "Verdict", "number", "CompiledRule", "atoms",
           "is_scaled", "compile_rules", "check", "default_rule_names"]

SATISFIED_, VIOLATED_, INCONCLUSIVE = "satisfied", "violated", "inconclusive"
#: From this many egos of a scenario on, the quantifiers that do not depend on the ego are
#: computed once for all of them (`stlkit.traffic.shared`); for fewer, ego by ego is cheaper.
SHARE_FROM = 8
FINITE = ("weak", "strong")


@dataclass
class Verdict:
    ego: int
    rule: str
    robustness: float  # min over the trace (in [-1, 1] for a rule of built-in predicates)
    satisfied: bool  # the verdict is "satisfied"
    first_violation_frame: int | None
    first_violation_s: float | None
    frames: np.ndarray = field(repr=False)  # (T,) frame numbers of the recording
    trace: np.ndarray = field(repr=False)  # (T,) robustness of the rule's body at each frame
    culprit: dict | None = None
    verdict: str = SATISFIED_  # satisfied, violated or inconclusive
    worst_frame: int | None = None  # the frame of the minimum (the first one, on a tie)
    worst_s: float | None = None

    def to_json(self, with_trace: bool = False) -> dict:
        out = {"ego": self.ego, "rule": self.rule, "verdict": self.verdict, "satisfied": self.satisfied,
               "robustness": number(self.robustness), "first_violation_frame": self.first_violation_frame,
               "first_violation_s": self.first_violation_s, "worst_frame": self.worst_frame, "worst_s": self.worst_s}
        if with_trace:
            out["frames"] = [int(f) for f in self.frames]
            out["trace"] = [number(v) for v in self.trace]
        if self.culprit is not None:
            out["culprit"] = self.culprit
        return out


def number(v: float) -> float | None:
    """A robustness for a report: full precision (so that -1e-16 stays a violation), None for NaN."""
    return None if math.isnan(v) else float(v)


@dataclass
class CompiledRule:
    """A rule compiled for one dt: its body's evaluators and what explains it."""

    name: str
    body: s.Formula
    evaluate: Callable  # the body's trace, judged as the chosen end of trace says
    hopeful: Callable | None  # the body with every cut-off obligation met (weak: to tell inconclusive)
    scaled: bool  # every atom is a built-in scaled predicate: clip to [-1, 1]
    quantifier: s.Forall | s.Exists | None
    per_vehicle: Callable | None  # body of the outer quantifier, one axis per vehicle
    atoms: list[tuple[s.Formula, Callable, tuple[Callable, Callable] | None]]  # (atom, value, sides)


def atoms(f: s.Formula) -> list[s.Formula]:
    """The leaves of a formula's Boolean structure (calls, comparisons, temporal and quantified
    subformulas), each once, in reading order."""
    found: list[s.Formula] = []

    def walk(node):
        if isinstance(node, (s.Not, s.And, s.Or, s.Implies)):
            for name in ("child", "left", "right"):
                if hasattr(node, name):
                    walk(getattr(node, name))
        elif node not in found and not isinstance(node, s.Const):
            found.append(node)

    walk(f)
    return found


def _decide(f: s.Formula, value: Callable[[s.Formula], float]) -> tuple[float, s.Formula | None]:
    """(robustness, the atom it comes from) of f's Boolean structure, from its atoms' values."""
    match f:
        case s.Not(child):
            rho, atom = _decide(child, value)
            return -rho, atom
        case s.And(l, r):
            return min(_decide(l, value), _decide(r, value), key=lambda p: _nan_as(p[0], math.inf))
        case s.Or(l, r):
            return max(_decide(l, value), _decide(r, value), key=lambda p: _nan_as(p[0], -math.inf))
        case s.Implies(l, r):
            (a, atom_a), b = _decide(l, value), _decide(r, value)
            return max(b, (-a, atom_a), key=lambda p: _nan_as(p[0], -math.inf))  # a tie names the consequent
        case s.Const(v):
            return (math.inf if v else -math.inf), None
    return value(f), f


def _nan_as(v: float, instead: float) -> float:
    """min and max skip NaN (an unobserved operand), as the evaluator does."""
    return instead if math.isnan(v) else v


def is_scaled(f: s.Formula, rules: RuleSet) -> bool:
    """Whether every atom of f (defs expanded) is a predicate whose robustness is scaled into
    [-1, 1], such as the traffic predicates, rather than a comparison or a predicate of one's own,
    whose robustness is a raw margin."""
    match f:
        case s.Compare():
            return False
        case s.Call(name):
            if name in rules.defs:
                return is_scaled(rules.defs[name].body, rules)
            spec = rules.registry.predicates.get(name)
            return spec is None or spec.scaled
        case s.Const():
            return True
    return all(is_scaled(getattr(f, k), rules) for k in ("child", "left", "right", "body") if hasattr(f, k))


def compile_rules(rules: RuleSet, names: Sequence[str], dt: float, params: Mapping[str, float] | None = None,
                  finite: str = "weak") -> list[CompiledRule]:
    if finite not in FINITE:
        raise UsageError(f"finite must be one of {', '.join(FINITE)}, got {finite!r}")
    registry = rules.registry
    out = []
    values = {**registry.default_params(), **rules.param_values(params)}

    def open_(f, variables):
        return compile_open(f, dt, variables, registry=registry, params=values, defs=rules.defs)

    for name in names:
        body = judged_body(rules.rules[name].body)
        main = rules.compile(name, dt, overrides=params, part=body, end=OBSERVED if finite == "weak" else VIOLATED)
        hopeful = rules.compile(name, dt, overrides=params, part=body, end=SATISFIED) if finite == "weak" else None
        quantifier = body if isinstance(body, (s.Forall, s.Exists)) else None
        inner, variables = (quantifier.body, (quantifier.var,)) if quantifier is not None else (body, ())
        per_vehicle = open_(inner, variables) if quantifier is not None else None
        explained = []
        for atom in atoms(inner):
            sides = None
            if isinstance(atom, s.Compare):  # `side > 0` has the side's value as robustness
                sides = (open_(s.Compare(atom.left, ">", s.Num(0.0)), variables),
                         open_(s.Compare(atom.right, ">", s.Num(0.0)), variables))
            explained.append((atom, open_(atom, variables), sides))
        out.append(CompiledRule(name, body, main, hopeful, is_scaled(body, rules), quantifier, per_vehicle,
                                explained))
    return out


def _explain(rule: CompiledRule, et: EgoTrace, t: int, frame: int) -> dict:
    trace = et.trace
    info: dict = {"frame": int(frame), "vehicle": None}
    column = None
    if rule.per_vehicle is not None and len(et.other_ids):
        values = np.broadcast_to(rule.per_vehicle(trace), trace.present.shape)[:, t]  # (N,)
        values = np.where(trace.present[:, t], values, np.nan)
        if not np.isnan(values).all():
            pick = np.nanargmin if isinstance(rule.quantifier, s.Forall) else np.nanargmax
            column = int(pick(values))
            info["vehicle"] = int(et.other_ids[column])
    if rule.quantifier is not None and column is None:
        info.update(atoms={}, sides={}, decided_by=None)
        return info

    def at(fn) -> float:
        a = fn(trace)
        if rule.quantifier is not None:
            a = a[min(column, a.shape[0] - 1)]
        return float(a[..., t])

    value = {atom: at(fn) for atom, fn, _ in rule.atoms}
    info["atoms"] = {s.unparse(atom): number(v) for atom, v in value.items()}
    info["sides"] = {s.unparse(atom): [number(at(l)), number(at(r))] for atom, _, sides in rule.atoms
                     if sides is not None for l, r in [sides]}
    inner = rule.quantifier.body if rule.quantifier is not None else rule.body
    _, decider = _decide(inner, lambda a: value.get(a, math.nan))
    info["decided_by"] = s.unparse(decider) if decider is not None else None
    return info


def check(scenario: Scenario, rules: RuleSet | None = None, ego: Iterable[int] | None = None,
          rule_names: Sequence[str] | None = None, params: Mapping[str, float] | None = None,
          explain: bool = False, progress: Callable[[int], None] | None = None,
          finite: str = "weak") -> list[Verdict]:
    """Verdicts of every (ego, rule) pair; every vehicle is an ego and the default rules
    (`RuleSet.default_rules`) are checked unless told otherwise."""
    rules = rules or load_rules()
    names = list(rule_names) if rule_names else rules.default_rules()
    for n in names:
        if n not in rules.rules:
            raise UsageError(f"unknown rule {n!r} (the rules are {', '.join(rules.rules)}){suggest(n, rules.rules)}")
    tr = scenario.traffic
    compiled = compile_rules(rules, names, tr.dt, params, finite)
    if ego is None:
        indices = np.arange(tr.num_vehicles)
    else:
        wanted = list(ego)
        known = set(int(i) for i in tr.ids)
        for e in wanted:
            if int(e) not in known:
                raise UsageError(f"unknown ego id {e}; the recording has vehicle ids {tr.ids.min()}..{tr.ids.max()}")
        indices = np.array([tr.index_of(int(e)) for e in wanted], dtype=int)
    first_frame = frame0(scenario)
    shared = None
    if len(indices) >= SHARE_FROM:  # quantifiers without the ego: once for all egos
        values = {**rules.registry.default_params(), **rules.param_values(params)}
        shared = SharedQuantifiers(scenario, rules, [r.body for r in compiled], tr.dt, values, rotated_boxes(scenario))
    bodies = [r.body for r in compiled]
    if shared is None or not batchable(bodies, rules, tr.dt, params):
        verdicts = []
        for k in indices:  # a loop over egos; each ego's rules are evaluated over all its frames at once
            et = ego_trace(scenario, int(k), shared)
            frames = first_frame + et.t0 + np.arange(et.trace.length)
            for rule in compiled:
                verdicts.append(_verdict(rule, et, frames, tr.dt, explain))
            if progress:
                progress(1)
        return verdicts
    # Many egos, rules that look only into the past: egos in batches, one evaluation per batch.
    # With no future operator no window is cut off by the end of a track, so the hopeful
    # judgement equals the verdict's and nothing is inconclusive.
    by_ego: dict[int, list[Verdict]] = {}
    axes = vehicle_axes(bodies, rules, frozenset(shared.tables))
    rows = Rows(tr, quantified_reach(bodies, rules, tr.dt, params))  # a slot holds one vehicle after another
    for batch in batches(tr, indices, axes, rows=rows):  # a loop over batches of egos
        eb = ego_batch(scenario, batch, shared, rows)
        frames = first_frame + eb.t0[:, None] + np.arange(eb.trace.present.shape[-1])  # (E, T)
        judged = [_judge_all(rule, _judged(rule, rule.evaluate(eb.trace)), eb.length, tr.ids[batch], eb.t0, frames,
                             tr.dt) for rule in compiled]  # per rule, a verdict per ego
        for i, k in enumerate(batch):  # per ego only its verdicts' explanations
            mine = by_ego[int(k)] = [verdicts[i] for verdicts in judged]
            if explain:
                alone = functools.cache(lambda k=int(k): ego_trace(scenario, k, shared))
                for rule, v in zip(compiled, mine):
                    _explain_broken(v, rule, alone)
            if progress:
                progress(1)
    return [v for k in indices for v in by_ego[int(k)]]


def _judged(rule: CompiledRule, values) -> np.ndarray:
    """A body's values as the verdict reads them: clipped to [-1, 1] for a rule of built-in predicates."""
    out = np.asarray(values, dtype=float)
    return np.clip(out, -1.0, 1.0) if rule.scaled else out


def _verdict(rule: CompiledRule, et: EgoTrace, frames: np.ndarray, dt: float, explain: bool) -> Verdict:
    trace = _judged(rule, rule.evaluate(et.trace))
    hopeful = None if rule.hopeful is None else (lambda: _judged(rule, rule.hopeful(et.trace)))
    v = _judge(rule, trace, hopeful, et.ego_id, et.t0, frames, dt)
    if explain:
        _explain_broken(v, rule, lambda: et)
    return v


def _explain_broken(v: Verdict, rule: CompiledRule, ego: Callable[[], EgoTrace]) -> None:
    """A verdict that is not satisfied gets the explanation of its worst frame; `ego()` gives the
    ego's own trace."""
    if v.worst_frame is not None and v.verdict != SATISFIED_:
        at = v.worst_frame - int(v.frames[0])  # the ego's frames are consecutive
        v.culprit = _explain(rule, ego(), at, v.worst_frame)


def _judge(rule: CompiledRule, trace: np.ndarray, hopeful: Callable[[], np.ndarray] | None, ego_id: int, t0: int,
           frames: np.ndarray, dt: float) -> Verdict:
    """The verdict on a body's values at the ego's frames (T,); `hopeful()` gives them with every
    cut-off obligation met, to tell an inconclusive violation (None: no window is cut off)."""
    v = _judge_all(rule, trace[None], np.array([len(trace)]), [ego_id], np.array([t0]), frames[None], dt)[0]
    if v.verdict == VIOLATED_ and hopeful is not None and not (hopeful() < 0).any():
        v.verdict = INCONCLUSIVE  # every violation comes from a window cut off by the end of the track
    return v


def _judge_all(rule: CompiledRule, values: np.ndarray, length: np.ndarray, ego_ids, t0: np.ndarray,
               frames: np.ndarray, dt: float) -> list[Verdict]:
    """The verdicts on a body's values for E egos at once (E, T): ego i's are values[i, :length[i]],
    at frames[i, :length[i]], from its sample t0[i] on; the rest of a row is padding. Satisfied or
    violated: an inconclusive one needs the hopeful values (`_judge`)."""
    E, T = values.shape
    own = np.where(np.arange(T) < length[:, None], values, np.nan)  # (E, T) the padding unobserved
    observed = ~np.isnan(own).all(axis=1)
    lowest = np.nanmin(np.where(observed[:, None], own, np.inf), axis=1)  # (E,)
    below = own < 0
    broken = below.any(axis=1)
    first = below.argmax(axis=1)  # the first violation, where there is one
    worst = (own == lowest[:, None]).argmax(axis=1)  # the first sample of the minimum
    out = []
    for i in range(E):  # per ego only the verdict's object
        n, start = int(length[i]), int(t0[i])
        t = int(first[i]) if broken[i] else None
        w = int(worst[i]) if observed[i] else None
        seconds = lambda j: round((start + j) * dt, 6)  # noqa: E731
        f = frames[i, :n]
        out.append(Verdict(int(ego_ids[i]), rule.name, float(lowest[i]) if observed[i] else math.nan, not broken[i],
                           int(f[t]) if t is not None else None, seconds(t) if t is not None else None, f,
                           values[i, :n], verdict=VIOLATED_ if broken[i] else SATISFIED_,
                           worst_frame=int(f[w]) if w is not None else None,
                           worst_s=seconds(w) if w is not None else None))
    return out


def default_rule_names(rules: RuleSet) -> list[str]:
    """The rules checked when none is named (see `RuleSet.default_rules`)."""
    return rules.default_rules()
