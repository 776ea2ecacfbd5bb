"""Quantifiers without the ego, computed once for all egos of a recording, give every ego the
values it gets when checked alone, frame by frame."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlkit.lang.parser import parse_formula
from stlkit.lang.semantics import Names
from stlkit.traffic import monitor
from stlkit.traffic.generator import GeneratorConfig
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.shared import shareable_quantifiers
from tests.examples import examples
from tests.recordings import SHORT_WARM_UP, generated

RULES = """
param v_slow = 12 m/s
def queue(x) := exists>=2 y: in_same_lane(x, y) & in_front_of(x, y) & y.speed < v_slow
def alone(x) := forall y: !in_same_lane(x, y) | !in_front_of(x, y) | x.rear - y.front > 30 m
def anyone(x) := exists y: left_of(y, x) & y.speed > x.speed

rule SHARED "ego-free quantifiers of all three kinds" (test):
    G(forall x: in_same_lane(ego, x) -> queue(x) | alone(x) | anyone(x))
rule TIMED "an ego-free quantifier under a temporal operator: not shared" (test):
    G(forall x: left_of(x, ego) -> O[0, 0.4 s] queue(x))
rule OWN "the same def about the ego: not shared" (test):
    G(queue(ego) -> speed < 15 m/s)
"""


@pytest.fixture(scope="module")
def rules(tmp_path_factory):
    path = tmp_path_factory.mktemp("rules") / "shared.stl"
    path.write_text(RULES)
    return load_rules(path)


@functools.lru_cache(maxsize=None)
def recording(seed: int):
    config = GeneratorConfig(duration=10.0, lanes=3, density=26.0, congested_left=5.0, cut_ins=0.6, seed=seed, warm_up=SHORT_WARM_UP)
    return generated(config, 1)


def both(scenario, rules, names, monkeypatch, every: int = 3):
    """The verdicts of every `every`-th vehicle, checked ego by ego and with the shared quantifiers."""
    egos = [int(i) for i in scenario.traffic.ids[::every]]
    with monkeypatch.context() as m:
        m.setattr(monitor, "SHARE_FROM", 10**9)
        alone = monitor.check(scenario, rules, ego=egos, rule_names=names)
    with monkeypatch.context() as m:
        m.setattr(monitor, "SHARE_FROM", 1)
        shared = monitor.check(scenario, rules, ego=egos, rule_names=names)
    return alone, shared


@settings(max_examples=examples(2), deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 5))
def test_the_builtin_rules_give_every_ego_its_own_values(seed, monkeypatch):
    rules = load_rules()
    for scenario in recording(seed):
        alone, shared = both(scenario, rules, None, monkeypatch)
        assert [(v.ego, v.rule) for v in alone] == [(v.ego, v.rule) for v in shared]
        for a, b in zip(alone, shared):
            np.testing.assert_array_equal(a.trace, b.trace, err_msg=f"ego {a.ego}, {a.rule}")
            assert a.verdict == b.verdict


def test_rules_of_ones_own_give_every_ego_its_own_values(rules, monkeypatch):
    for scenario in recording(7):
        alone, shared = both(scenario, rules, ["SHARED", "TIMED", "OWN"], monkeypatch, every=5)
        for a, b in zip(alone, shared):
            np.testing.assert_array_equal(a.trace, b.trace, err_msg=f"ego {a.ego}, {a.rule}")
        assert any(v.verdict == "violated" for v in alone if v.rule == "SHARED")


def test_which_quantifiers_are_shared(rules):
    names = Names(rules.registry, rules.param_values(), dict(rules.defs))
    shared = shareable_quantifiers([rules.rules["SHARED"].body], names)
    assert sorted(outer for _, outer in shared) == ["x", "x", "x"]  # queue, alone, anyone: their parameter
    assert {s.var for s, _ in shared} == {"y"}
    for bad in ("forall x: in_same_lane(ego, x)",  # mentions the ego
                "forall x: x.speed < speed",  # a bare signal is the ego's
                "forall x: exists y: O[0, 1 s] in_front_of(x, y)"):  # a temporal operator inside
        assert shareable_quantifiers([parse_formula(bad)], names) == [], bad
    nested = shareable_quantifiers([parse_formula("forall x: exists y: in_front_of(x, y) & (exists z: in_front_of(y, z))")],
                                   names)
    assert [(q.var, outer) for q, outer in nested] == [("z", "y")]  # only the innermost: the others hold one


LOOKS_BACK = '''\
import numpy as np

import stlkit

REGISTRY = stlkit.Registry()


@REGISTRY.predicate("vehicle", "vehicle")
def faster_than_before(ctx, a, b):
    """a faster now than b one sample earlier: it reads along time."""
    before = np.concatenate([b.vx[..., :1], b.vx[..., :-1]], axis=-1)
    return (a.vx - before) / 10.0
'''


def test_a_quantifier_that_calls_a_plugin_is_not_shared(tmp_path, monkeypatch):
    """A plugin's predicate may read along time (this one does): shared, it would see frames of
    different times side by side and slots that change vehicle; it is evaluated ego by ego."""
    from stlkit.traffic.plugins import load_plugins
    from stlkit.traffic.predicates import REGISTRY
    from stlkit.traffic.shared import SharedQuantifiers

    plugin = tmp_path / "looks_back.py"
    plugin.write_text(LOOKS_BACK)
    registry = load_plugins([str(plugin)], REGISTRY, entry_points=False)
    path = tmp_path / "plugin.stl"
    path.write_text('rule BACK "a plugin inside an ego-free quantifier" (test):\n'
                    '    G(forall x: left_of(x, ego) -> exists y: in_same_lane(x, y) & in_front_of(x, y) & faster_than_before(x, y))\n')
    rules = load_rules(path, registry=registry)
    scenario = recording(7)[0]
    assert not SharedQuantifiers(scenario, rules, [rules.rules["BACK"].body], 0.04, rules.param_values(), True)
    alone, shared = both(scenario, rules, ["BACK"], monkeypatch)
    for a, b in zip(alone, shared):
        np.testing.assert_array_equal(a.trace, b.trace, err_msg=f"ego {a.ego}")
    assert any(v.verdict == "violated" for v in alone) and any(v.verdict == "satisfied" for v in alone)
