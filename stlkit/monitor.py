"""Check every vehicle of a scenario against the rules: verdicts, traces and explanations.

A rule `G(body)` is judged by the robustness of its body at each of the ego's frames (the trace);
its robustness is the minimum of that trace, clipped to [-1, 1]. Rules of any other form are
judged by their robustness at the ego's first frame. The explanation of a violation names the
vehicle that decided the rule's outer quantifier at the first violating frame, and the values of
the predicates the rule calls, for that vehicle, at that frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

from stlkit import syntax as s
from stlkit.compile import compile_open
from stlkit.errors import UsageError
from stlkit.predicates import REGISTRY
from stlkit.program import RuleSet, load_rules
from stlkit.recordings import frame0
from stlkit.semantics import suggest
from stlkit.traffic import EgoTrace, ego_trace
from stlkit.world import Scenario


@dataclass
class Verdict:
    ego: int
    rule: str
    robustness: float  # min over the trace, in [-1, 1]
    satisfied: bool
    first_violation_frame: int | None
    first_violation_s: float | None
    frames: np.ndarray = field(repr=False)  # (T,) frame numbers of the recording
    trace: np.ndarray = field(repr=False)  # (T,) robustness of the rule's body at each frame
    culprit: dict | None = None

    def to_json(self, with_trace: bool = False) -> dict:
        out = {"ego": self.ego, "rule": self.rule, "robustness": _num(self.robustness),
               "satisfied": self.satisfied, "first_violation_frame": self.first_violation_frame,
               "first_violation_s": self.first_violation_s}
        if with_trace:
            out["frames"] = [int(f) for f in self.frames]
            out["trace"] = [_num(v) for v in self.trace]
        if self.culprit is not None:
            out["culprit"] = self.culprit
        return out


def _num(v: float) -> float | None:
    return None if math.isnan(v) else round(float(v), 6)


@dataclass
class CompiledRule:
    """A rule compiled for one dt: its body's evaluator and what explains it."""

    name: str
    body: s.Formula
    evaluate: Callable
    quantifier: s.Forall | s.Exists | None
    per_vehicle: Callable | None  # body of the outer quantifier, one axis per vehicle
    atoms: list[tuple[str, Callable]]  # (text, evaluator with the quantified vehicle on axis 1)


def _outer_body(f: s.Formula) -> s.Formula:
    return f.child if isinstance(f, s.Always) and f.lo == 0 and f.hi == math.inf else f


def _calls(f: s.Formula) -> list[s.Call]:
    """The calls of a formula outside nested quantifiers (their variables are bound there only)."""
    found: list[s.Call] = []

    def walk(node):
        if isinstance(node, s.Call):
            if node not in found:
                found.append(node)
        elif not isinstance(node, (s.Forall, s.Exists, s.Compare, s.Const)):
            for name in ("child", "left", "right"):
                if hasattr(node, name):
                    walk(getattr(node, name))

    walk(f)
    return found


def compile_rules(rules: RuleSet, names: Sequence[str], dt: float,
                  params: Mapping[str, float] | None = None) -> list[CompiledRule]:
    out = []
    values = {**REGISTRY.default_params(), **rules.param_values(params)}
    for name in names:
        rule = rules.rules[name]
        body = _outer_body(rule.body)
        whole = rules.compile(name, dt, REGISTRY, params, part=body)
        quantifier = body if isinstance(body, (s.Forall, s.Exists)) else None
        per_vehicle, atoms = None, []
        if quantifier is not None:
            per_vehicle = compile_open(quantifier.body, dt, (quantifier.var,), registry=REGISTRY, params=values,
                                       defs=rules.defs)
            atoms = [(s.unparse(c), compile_open(c, dt, (quantifier.var,), registry=REGISTRY, params=values,
                                                 defs=rules.defs))
                     for c in _calls(quantifier.body)]
        else:
            atoms = [(s.unparse(c), compile_open(c, dt, (), registry=REGISTRY, params=values, defs=rules.defs))
                     for c in _calls(body)]
        out.append(CompiledRule(name, body, whole, quantifier, per_vehicle, atoms))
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
    predicates = {}
    for text, fn in rule.atoms:
        a = fn(trace)
        if rule.quantifier is not None:
            if column is None:
                continue
            a = a[min(column, a.shape[0] - 1)]
        predicates[text] = _num(float(a[..., t]))
    info["predicates"] = predicates
    return info


def check(scenario: Scenario, rules: RuleSet | None = None, ego: Iterable[int] | None = None,
          rule_names: Sequence[str] | None = None, params: Mapping[str, float] | None = None,
          explain: bool = False, progress: Callable[[int], None] | None = None) -> list[Verdict]:
    """Verdicts of every (ego, rule) pair; every vehicle is an ego and every rule of the default
    rule book is checked unless told otherwise."""
    rules = rules or load_rules()
    names = list(rule_names) if rule_names else default_rule_names(rules)
    for n in names:
        if n not in rules.rules:
            raise UsageError(f"unknown rule {n!r} (the rules are {', '.join(rules.rules)}){suggest(n, rules.rules)}")
    tr = scenario.traffic
    compiled = compile_rules(rules, names, tr.dt, params)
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
    verdicts = []
    for k in indices:  # a loop over egos; each ego's rules are evaluated over all its frames at once
        et = ego_trace(scenario, int(k))
        frames = first_frame + et.t0 + np.arange(et.trace.length)
        for rule in compiled:
            trace = np.clip(np.asarray(rule.evaluate(et.trace), dtype=float), -1.0, 1.0)
            robustness = float(np.nanmin(trace)) if not np.isnan(trace).all() else math.nan
            bad = np.flatnonzero(trace < 0)
            t = int(bad[0]) if len(bad) else None
            verdict = Verdict(et.ego_id, rule.name, robustness, not len(bad),
                              int(frames[t]) if t is not None else None,
                              round((et.t0 + t) * tr.dt, 6) if t is not None else None, frames, trace)
            if explain and t is not None:
                verdict.culprit = _explain(rule, et, t, frames[t])
            verdicts.append(verdict)
        if progress:
            progress(1)
    return verdicts


def default_rule_names(rules: RuleSet) -> list[str]:
    """The rules of the first rule book, or every rule when there is none."""
    if rules.rulebooks:
        return list(rules.rulebook().rules)
    return list(rules.rules)
