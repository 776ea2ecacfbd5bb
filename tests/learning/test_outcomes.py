"""The comparison of the experiment: counts, pairs, foresight-required episodes and targets, by hand."""

from dataclasses import dataclass

import pytest

from stlkit.learning.outcomes import MARGIN, counts, foresight_required, paired, summarise, targets
from stlkit.learning.stats import mcnemar


@dataclass
class FakeCase:
    name: str
    kind: str
    family: bool = False


def episode(i6=False, g1=False, i2=False, fault=False, other=False, goal=True):
    """A held-out episode as JSON: which rules it broke, how it ended."""
    rho = lambda bad: -0.1 if bad else 0.1  # noqa: E731
    return {"robustness": {"R_G1": rho(g1), "R_I6": rho(i6), "R_I2": rho(i2)}, "collision": fault or other,
            "ego_at_fault": fault, "goal_reached": goal, "termination": "goal" if goal else "time_limit"}


def test_counts_by_hand():
    eps = [episode(i6=True), episode(i6=True, fault=True, goal=False), episode(other=True), episode()]
    c = counts(eps)
    assert (c["R_I6"]["k"], c["R_I6"]["n"], c["R_I6"]["share"]) == (2, 4, 0.5)
    assert c["ego_at_fault"]["k"] == 1 and c["other_collisions"]["k"] == 1 and c["goal"]["k"] == 3
    assert c["R_G1"]["k"] == 0 and c["R_G1"]["wilson"][0] == 0.0
    assert c["goal_kept"]["k"] == 2  # the first broke R_I6; a collision the ego did not cause keeps it


def test_a_goal_counts_as_kept_only_without_a_violation_or_a_collision_of_the_ego():
    eps = [episode(), episode(g1=True), episode(i2=True), episode(i6=True), episode(fault=True),
           episode(other=True), episode(goal=False)]
    assert counts(eps)["goal_kept"]["k"] == 2
    assert counts(eps)["goal"]["k"] == 6


def test_pairs_count_discordant_episodes_per_seed_and_pooled():
    import numpy as np

    ref = [episode(i6=True), episode(i6=True), episode(i6=True), episode()]
    learned = {"0": [episode(), episode(), episode(i6=True), episode(i6=True)],  # b = 1, c = 2
               "1": [episode(), episode(), episode(), episode()]}  # b = 0, c = 3
    p = paired(learned, ref, "R_I6", np.random.default_rng(0))
    assert p["per_seed"]["0"] | {} == {"learned": 2, "reference": 3, "n": 4, "b": 1, "c": 2, "mcnemar_p": mcnemar(1, 2)}
    assert (p["per_seed"]["1"]["b"], p["per_seed"]["1"]["c"]) == (0, 3)
    pooled = p["pooled"]
    assert (pooled["learned"], pooled["reference"], pooled["n"], pooled["b"], pooled["c"]) == (2, 6, 8, 1, 5)
    assert pooled["mcnemar_p"] == pytest.approx(2 * (1 + 6) / 64)
    assert pooled["difference"] == pytest.approx((2 - 6) / 8)
    assert pooled["difference_ci"][0] <= pooled["difference"] <= pooled["difference_ci"][1]
    assert p["spread"] == {"mean": 1.0, "sd": pytest.approx(2 ** 0.5), "min": 0, "max": 2}


def test_foresight_required_is_kept_by_the_oracle_and_broken_by_the_rulebook_planner():
    baselines = {"oracle": [episode(), episode(i6=True), episode(), episode()],
                 "rulebook": [episode(i6=True), episode(i6=True), episode(), episode(i6=True)]}
    assert foresight_required(baselines, "R_I6").tolist() == [True, False, False, True]


def fake_run(episodes, weight=3.0, truck_kept=True, auc=0.9):
    truck_rho = 0.05 if truck_kept else -0.05
    fore = {part: {r: {"critic": {"auc": auc}, "baseline": {"auc": 0.6}, "positives": 5, "negatives": 20}
                   for r in ("R_G1", "R_I6", "R_I2")} for part in ("windows", "families")}
    truck = {n: {"robustness": {"R_I6": truck_rho if n.startswith("learned") else -0.05}, "termination": "goal",
                 "collision": False, "ego_at_fault": False} for n in ("learned (2 s)", "learned", "rulebook")}
    return {"episodes": episodes, "weight": weight, "foresight": fore, "truck_and_sign": truck,
            "wall_s": {"training": 60.0}}


def scenario_of_twenty():
    """20 held-out cases; the rule-book baseline breaks R_I6 in the first 8, the oracle in none."""
    held = [FakeCase(f"c{i}", "truck_and_sign" if i < 10 else "free", i < 10) for i in range(20)]
    ref = [episode(i6=i < 8) for i in range(20)]
    baselines = {"baseline": ref, "rulebook": ref, "keep_right": ref, "oracle": [episode() for _ in range(20)]}
    return held, baselines


def test_targets_met_when_the_learned_planner_keeps_what_the_rulebook_breaks():
    held, baselines = scenario_of_twenty()
    runs = {s: fake_run([episode(i6=(i == 0)) for i in range(20)]) for s in range(5)}  # keeps 7 of the 8
    summary = summarise(baselines, runs, held)
    need = summary["foresight_required"]["R_I6"]
    assert need["episodes"] == 8 and need["learned_kept"]["k"] == 35 and need["learned_kept"]["n"] == 40
    assert need["kinds"] == {"truck_and_sign": 8}
    t = {x["target"]: x for x in targets(summary, total_s=60 * 60.0)}
    assert all(x["met"] for x in t.values()), [x for x in t.values() if not x["met"]]
    i6 = summary["comparison"]["R_I6"]["pooled"]
    assert (i6["b"], i6["c"]) == (0, 35) and i6["mcnemar_p"] < 1e-9


def test_targets_missed_one_by_one():
    held, baselines = scenario_of_twenty()
    runs = {0: fake_run([episode(i6=(i < 9)) for i in range(20)], truck_kept=False, auc=0.7),
            1: fake_run([episode(i6=(i < 8), g1=(i == 10), fault=(i == 11)) for i in range(20)], auc=0.7)}
    summary = summarise(baselines, runs, held)
    met = [x["target"] for x in targets(summary, total_s=100 * 60.0) if x["met"]]
    assert met == ["the goal reached at least as often as by the rule-book baseline"]
    g1 = summary["comparison"]["R_G1"]["pooled"]
    assert g1["difference"] == pytest.approx(1 / 40) and g1["difference_ci"][1] > MARGIN


def hand_summary(kept_share=0.7, i6=(10, 40, 2, 32), upper=0.0):
    """A summary with the numbers the targets read, each set by hand: the foresight-required share
    kept, R_I6's pooled (learned, reference, b, c), and the upper end of R_G1's difference."""
    learned, reference, b, c = i6
    pooled = lambda hi: {"learned": 1, "reference": 1, "n": 100, "b": 0, "c": 0, "mcnemar_p": 1.0,  # noqa: E731
                         "difference": 0.0, "difference_ci": [0.0, hi]}
    return {"seeds": ["0"],
            "foresight_required": {"R_I6": {"episodes": 10, "learned_kept": {"k": 0, "n": 10, "share": kept_share,
                                                                             "wilson": [0.0, 1.0]}}},
            "comparison": {"R_I6": {"pooled": {"learned": learned, "reference": reference, "n": 100, "b": b, "c": c,
                                               "mcnemar_p": mcnemar(b, c)},
                                    "per_seed": {"0": {"learned": learned, "reference": reference}}},
                           "R_G1": {"pooled": pooled(upper)}, "ego_at_fault": {"pooled": pooled(0.0)},
                           "goal": {"pooled": {"learned": 1, "reference": 1, "n": 100}}},
            "truck_and_sign": {"0": {"learned (2 s)": {"kept": True}}},
            "foresight": {"windows": {r: {"critic_auc_mean": 0.9, "critic_auc_per_seed": [0.9],
                                          "baseline_auc_mean": 0.5} for r in ("R_I6", "R_G1")}}}


def met(summary, start):
    (t,) = [t for t in targets(summary) if t["target"].startswith(start)]
    return t["met"]


def test_the_foresight_required_share_is_met_at_sixty_percent():
    assert met(hand_summary(kept_share=0.6), "foresight-required")
    assert not met(hand_summary(kept_share=0.55), "foresight-required")


def test_the_non_inferiority_margin_is_two_points():
    assert met(hand_summary(upper=0.02), "no more R_G1")
    assert not met(hand_summary(upper=0.025), "no more R_G1")


def test_significantly_more_r_i6_violations_is_no_success():
    assert met(hand_summary(i6=(10, 40, 2, 32)), "R_I6: learned breaks it less often")
    worse = hand_summary(i6=(40, 10, 32, 2))
    assert mcnemar(32, 2) < 0.05 and not met(worse, "R_I6: learned breaks it less often")
    assert not met(worse, "R_I6: in every seed")
