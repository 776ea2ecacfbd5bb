"""Egos checked in batches get the verdicts, traces and explanations they get checked one by one."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlkit.lang import syntax as s
from stlkit.lang.parser import parse_formula
from stlkit.traffic import ego_batches, monitor
from stlkit.traffic.ego_batches import BUDGET, batchable, batches, ego_batch, vehicle_axes
from stlkit.traffic.generator import GeneratorConfig
from stlkit.traffic.highd import read_recording, write_recording
from stlkit.traffic.rulefiles import builtin_rules_dir, load_rules
from stlkit.traffic.traces import ego_trace
from tests.examples import examples
from tests.recordings import SHORT_WARM_UP, generated

OWN = """
rule CLOSE "a past window over the others, arithmetic of the input's columns" (test):
    G(forall x: in_same_lane(ego, x) & in_front_of(ego, x)
                -> H[0, 0.4 s](x.rear - ego.front > 0.5 s * ego.vx) | O[0, 1 s] cut_in(x, ego))
rule SLOW "the ego alone, and a previous sample" (test):
    G(P(speed > 10 m/s) -> speed > 8 m/s)
"""


@functools.lru_cache(maxsize=None)
def recording(seed: int):
    config = GeneratorConfig(duration=25.0, lanes=3, density=24.0, cut_ins=0.6, seed=seed, warm_up=SHORT_WARM_UP)
    return generated(config, 1)


@pytest.fixture(scope="module")
def rules(tmp_path_factory):
    path = tmp_path_factory.mktemp("rules") / "own.stl"
    path.write_text(OWN)
    return load_rules([builtin_rules_dir(), path])


def one_by_one(monkeypatch, *args, **options):
    with monkeypatch.context() as m:
        m.setattr(monitor, "batchable", lambda *a, **k: False)
        return monitor.check(*args, **options)


def assert_same(batched, alone):
    assert len(batched) == len(alone)
    for a, b in zip(batched, alone):
        assert a.to_json(with_trace=True) == b.to_json(with_trace=True)
        np.testing.assert_array_equal(a.trace, b.trace)  # bit for bit, NaN where NaN


@settings(max_examples=examples(3), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2), budget=st.sampled_from([1, 20_000, BUDGET]), direction=st.integers(0, 1))
def test_batches_give_every_ego_its_own_verdicts(rules, monkeypatch, seed, budget, direction):
    """Whatever the batch size (one ego per batch, a few, many), every ego's trace and verdict is
    the one checked alone, for the built-in rules and for rules of one's own with past windows."""
    scenario = recording(seed)[direction]
    names = ["R_G1", "R_I2", "R_I6", "CLOSE", "SLOW"]
    monkeypatch.setattr(ego_batches, "BUDGET", budget)
    monkeypatch.setattr(monitor, "batches", lambda tr, egos, axes, rows: batches(tr, egos, axes, budget, rows))
    batched = monitor.check(scenario, rules, rule_names=names, explain=True)
    alone = one_by_one(monkeypatch, scenario, rules, rule_names=names, explain=True)
    assert_same(batched, alone)
    assert any(v.verdict == "violated" and v.culprit for v in batched)  # explanations were compared too


def test_a_highd_recording_in_batches_reads_its_boxes_and_columns(rules, monkeypatch, tmp_path):
    write_recording(recording(1), tmp_path / "01_tracks.csv")
    scenario = read_recording(tmp_path / "01_tracks.csv")[0]
    assert scenario.traffic.box is not None and "thw" in scenario.traffic.columns
    path = tmp_path / "thw.stl"
    path.write_text('rule THW "headway from the recording" (test):\n    G(thw > 0.3 s | thw < 0.01 s)\n')
    rs = load_rules([builtin_rules_dir(), path], signals=["thw"])
    names = ["R_G1", "R_I2", "THW"]
    assert_same(monitor.check(scenario, rs, rule_names=names), one_by_one(monkeypatch, scenario, rs, rule_names=names))


def test_a_rule_that_looks_ahead_is_judged_ego_by_ego(rules):
    ahead = parse_formula("forall x: left_of(x, ego) -> F[0, 1 s] in_rightmost_lane(ego)")
    assert not batchable([ahead], rules, 0.04)
    assert batchable([rules.rules[n].body.child for n in ("R_G1", "R_I2", "R_I6", "CLOSE", "SLOW")], rules, 0.04)


def test_a_plugins_predicate_or_signal_is_judged_ego_by_ego(tmp_path):
    """A plugin's function may look along time or across vehicles, and would see the padding."""
    from stlkit.traffic.plugins import load_plugins
    from stlkit.traffic.predicates import REGISTRY

    plugin = tmp_path / "mine.py"
    plugin.write_text("import numpy as np\nimport stlkit\nREGISTRY = stlkit.Registry()\n\n"
                      "@REGISTRY.predicate('vehicle')\ndef ahead_of_the_mean(ctx, a):\n"
                      "    return a.x - np.nanmean(a.x, axis=-1, keepdims=True)\n\n"
                      "@REGISTRY.signal('m')\ndef x_twice(ctx, v):\n    return 2 * v.x\n")
    registry = load_plugins([str(plugin)], REGISTRY, entry_points=False)
    path = tmp_path / "mine.stl"
    path.write_text('rule MEAN "a plugin predicate" (test):\n    G(ahead_of_the_mean(ego) | speed > 0 m/s)\n'
                    'rule TWICE "a plugin signal" (test):\n    G(x_twice > 0 m)\n'
                    'rule SPEED "built-in only" (test):\n    G(speed > 0 m/s)\n')
    rs = load_rules(path, registry=registry)
    body = {n: rs.rules[n].body.child for n in rs.rules}
    assert not batchable([body["MEAN"]], rs, 0.04) and not batchable([body["TWICE"]], rs, 0.04)
    assert batchable([body["SPEED"]], rs, 0.04)


def test_vehicle_axes_count_the_nesting_that_is_left_per_ego(rules):
    r_i2 = rules.rules["R_I2"].body.child
    assert vehicle_axes([r_i2], rules) == 2  # forall x, and in_congestion's exists>=3 y
    shared = frozenset(n for n in _quantifiers(rules, r_i2) if isinstance(n, s.Exists))
    assert vehicle_axes([r_i2], rules, shared) == 1
    assert vehicle_axes([rules.rules["R_I6"].body.child], rules) == 0


def _quantifiers(rules, f):
    out = []

    def walk(node):
        if isinstance(node, (s.Forall, s.Exists)):
            out.append(node)
        if isinstance(node, s.Call) and node.name in rules.defs:
            walk(rules.defs[node.name].body)
        for k in ("child", "left", "right", "body"):
            if isinstance(getattr(node, k, None), s.Formula):
                walk(getattr(node, k))

    walk(f)
    return out


@pytest.mark.parametrize("budget, axes", [(1, 1), (30_000, 1), (BUDGET, 1), (BUDGET, 2)])
def test_batches_hold_every_ego_once_within_the_budget(budget, axes):
    tr = recording(0)[0].traffic
    egos = np.arange(tr.num_vehicles)[::2]
    parts = batches(tr, egos, axes, budget)
    assert sorted(np.concatenate(parts).tolist()) == egos.tolist()
    for part in parts:
        eb = ego_batch(recording(0)[0], part)
        E, N, T = eb.trace.present.shape
        assert len(part) == 1 or E * N ** axes * T <= budget
        assert T == tr.count[part].max() and (eb.length == tr.count[part]).all()


def test_each_ego_of_a_batch_holds_the_vehicles_of_its_own_trace():
    scenario = recording(2)[1]
    tr = scenario.traffic
    part = np.arange(0, tr.num_vehicles, 5)
    eb = ego_batch(scenario, part)
    for i, k in enumerate(part):  # a loop over a few egos of a test
        et = ego_trace(scenario, int(k))
        n, N = int(eb.length[i]), len(et.other_ids)
        np.testing.assert_array_equal(eb.trace.present[i, :N, :n], et.trace.present)
        assert not eb.trace.present[i, N:].any() and not eb.trace.present[i, :, n:].any()
        for name in ("x", "vx", "hx", "length"):
            np.testing.assert_array_equal(eb.trace.others[name][i, :N, :n], et.trace.others[name])
            np.testing.assert_array_equal(eb.trace.signals[name][i, :n], et.trace.signals[name])


# --- a slot holds one vehicle after another -----------------------------------------------------

def _one_after_another(gaps: list[int], length: int = 6, dt: float = 0.2):
    """An ego present throughout and vehicles ahead of it in its lane, each present for `length`
    samples, the next one entering gaps[i] samples after the previous one's last; each at its own
    speed, so that a value reading a sample of the vehicle before would differ."""
    from stlkit.traffic.strategies import scenario_of

    T = 1 + len(gaps) * length + sum(gaps) + 2
    t = np.arange(T)
    vehicles = {1: {"x": 20.0 * t * dt, "y": 1.75, "vx": 20.0}}
    first = 1
    for i, gap in enumerate(gaps):
        present = (t >= first) & (t < first + length)
        speed = 14.0 + 3.0 * i
        vehicles[i + 2] = {"x": 30.0 + speed * t * dt, "y": 1.75, "vx": speed, "present": present}
        first += length + gap
    return scenario_of(vehicles, dt)


def test_two_vehicles_share_a_row_once_the_later_enters_reach_samples_after_the_earlier_left():
    tr = _one_after_another([3, 5, 0]).traffic  # the ego (index 0) throughout; 3, then 5 samples between
    assert ego_batches.Rows(tr, 3.0).of.tolist() == [0, 1, 1, 1]  # a gap of exactly the reach: shared
    assert ego_batches.Rows(tr, 4.0).of.tolist() == [0, 1, 2, 1]
    assert ego_batches.Rows(tr, 15.0).of.tolist() == [0, 1, 2, 3]  # the third enters 14 after the first left
    assert ego_batches.Rows(tr, 14.0).of.tolist() == [0, 1, 2, 1]
    assert ego_batches.Rows(tr).of.tolist() == [0, 1, 2, 3]  # unbounded: a row each


@pytest.fixture(scope="module")
def ahead(tmp_path_factory):
    """Rules with a past window of 1 to 4 samples (0.2 s each) over each vehicle ahead, one with a
    previous sample around it: AHEAD_<samples>_<0 or 1>."""
    text = ""
    for window in range(1, 5):
        for previous in (0, 1):
            w = f"{window * 0.2:.1f} s"
            inner = f"H[0, {w}](x.vx > 16 m/s) | O[0, {w}](x.vx < 18 m/s)"
            text += (f'rule AHEAD_{window}_{previous} "a past window over each vehicle ahead" (test):\n'
                     f'    G(forall x: in_front_of(ego, x) -> {f"P({inner})" if previous else inner})\n')
    path = tmp_path_factory.mktemp("ahead") / "ahead.stl"
    path.write_text(text)
    return load_rules(path)


@settings(max_examples=examples(60), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(gaps=st.lists(st.integers(0, 6), min_size=2, max_size=5), window=st.integers(1, 4),
       previous=st.integers(0, 1))
def test_vehicles_in_one_row_never_see_each_other(ahead, monkeypatch, gaps, window, previous):
    """Whatever the gaps between the vehicles, around the reach of a past window and of a previous
    sample, batched egos get the values they get checked one by one."""
    scenario = _one_after_another(gaps)
    monkeypatch.setattr(monitor, "SHARE_FROM", 1)  # batches even for these few egos
    names = [f"AHEAD_{window}_{previous}"]
    batched = monitor.check(scenario, ahead, rule_names=names)
    assert_same(batched, one_by_one(monkeypatch, scenario, ahead, rule_names=names))
