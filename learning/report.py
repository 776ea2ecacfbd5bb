"""results.md: the experiment's numbers as tables, its figures, and each target met or not.

Written from the same dictionary as results.json, so the page never says what the file does not.
"""

from __future__ import annotations

from pathlib import Path

from stlkit.traffic.files import write_text

STATUS = {"returned": "returned", "stayed": "never left it", "not_back": "not back by the sign",
          "no_sign": "sign not reached"}
RULE_NAMES = {"R_G1": "safe distance", "R_I6": "no overtaking: rightmost lane", "R_I2": "not faster than the left"}


def _ci(pair, pct: bool = False, digits: int = 3) -> str:
    if pair is None or pair[0] is None:
        return "–"
    if pct:
        return f"[{100 * pair[0]:.0f}, {100 * pair[1]:.0f}] %"
    return f"[{pair[0]:+.{digits}f}, {pair[1]:+.{digits}f}]"


def _num(v, fmt: str = "{:.3f}") -> str:
    return "–" if v is None else fmt.format(v)


def _minutes(seconds) -> str:
    return "–" if seconds is None else f"{seconds / 60:.1f} min"


def markdown(r: dict, figures: str = "figures") -> str:
    """The page: set-up, training, held-out comparison, truck and sign, heatmaps, targets."""
    c, sc, ev = r["config"], r["scenarios"], r["evaluation"]
    s = ev["summary"]
    planners = list(s)
    n = s[planners[0]]["episodes"]
    lines = ["# Experiment results", ""]
    source = f"real highD recordings (`{Path(c['highd']).name}`)" if c.get("highd") else "generated highD-format traffic"
    lines += [f"Seed {c['seed']}; {sc['count']} windows of 40 s of {source}, each with a no-overtaking sign at "
              f"a random x in 100–350 m; {sc['train']} to train on, {sc['held_out']} held out. "
              f"{c['steps']} environment steps per training phase. Reproduce with "
              f"`stlkit experiment --out DIR --scenarios {c['scenarios']} --steps {c['steps']} --seed {c['seed']}"
              + (f" --highd {Path(c['highd']).name}" if c.get("highd") else "") + "`.", ""]
    if c["steps"] < 20000:
        lines += [f"**Smaller than the paper's set-up:** {c['steps']} steps per phase instead of 20 000, to fit the "
                  "time available on the two-core machine; the numbers below are those of this run.", ""]
    lines += ["| kind of window | train | held out |", "|---|---|---|"]
    lines += [f"| {k} | {v['train']} | {v['held_out']} |" for k, v in sc["kinds"].items()]
    lines += [""]

    lines += ["## Targets", "", "| target | met | numbers |", "|---|---|---|"]
    lines += [f"| {t['target']} | {'yes' if t['met'] else '**no**'} | {t['detail']} |" for t in r["targets"]]
    lines += [""]

    lines += ["## Training", "",
              "| phase | updates | explained variance (last) | (mean of last 10 %) | episode reward mean (last) "
              "| steps/s | wall time |", "|---|---|---|---|---|---|---|"]
    for rule, t in r["training"].items():
        lines.append(f"| {rule} | {t['updates']} | {_num(t['final_explained_variance'])} | "
                     f"{_num(t['late_explained_variance'])} | {_num(t['final_episode_reward_mean'], '{:.1f}')} | "
                     f"{_num(t['steps_per_second'], '{:.1f}')} | {_minutes(t['wall_s'])} |")
    lines += ["", f"![explained variance]({figures}/explained_variance.png)", "",
              f"![episode reward mean]({figures}/episode_reward_mean.png)", ""]

    cw = r["critic_weight"]
    lines += ["## The learned planner", "",
              "The baseline planner (standard costs and the immediate rule cost of R_G1, R_I6 and R_I2) plus the "
              f"three critics, each as a cost −w·V. The weight w = **{cw['chosen']:g}** was chosen on the "
              f"{sc['train']} training windows, driven from their own starts (the held-out windows played no "
              "part): the fewest collisions, then the fewest episodes breaking R_G1, R_I6, R_I2, in the rule "
              "book's order, then the smallest weight. The critics trained with w = "
              + ", ".join(sorted({_num(t.get("trained_weight"), "{:g}") for t in r["training"].values()})) + ".", "",
              "| w on the training windows | collisions | R_G1 broken | R_I6 broken | R_I2 broken |",
              "|---|---|---|---|---|"]
    for w, counts in cw["on_training_windows"].items():
        label = "0 (baseline)" if float(w) == 0 else (f"**{float(w):g}**" if float(w) == cw["chosen"] else f"{float(w):g}")
        lines.append(f"| {label} | {counts['collisions']} | {counts['R_G1']} | {counts['R_I6']} | {counts['R_I2']} |")
    lines += [""]

    lines += ["## Held-out episodes", "",
              f"{n} held-out windows, each driven by both planners from the same start; every episode judged by "
              "`stlkit.traffic.monitor.check` (what `stlkit check` says on the episode file). Intervals: percentile "
              "bootstrap, 95 %, over episodes.", "",
              "| rule | planner | episodes violating | share [95 % CI] | mean min robustness [95 % CI] "
              "| mean time broken [s] |", "|---|---|---|---|---|---|"]
    for rule in s[planners[0]]["rules"]:
        for p in planners:
            x = s[p]["rules"][rule]
            lines.append(f"| {rule} ({RULE_NAMES.get(rule, '')}) | {p} | {x['violations']} / {n} | "
                         f"{100 * x['violation_share']:.0f} % {_ci(x['violation_share_ci'], pct=True)} | "
                         f"{x['mean_min_robustness']:+.4f} {_ci(x['mean_min_robustness_ci'], digits=4)} | "
                         f"{_num(x.get('mean_violation_s'), '{:.1f}')} |")
    lines += ["", "| planner | collisions | goal reached | mean time to goal [s] | endings | R_I6: back in the "
                  "rightmost lane before the sign |", "|---|---|---|---|---|---|"]
    for p in planners:
        x = s[p]
        b = x["R_I6_back_in_lane"]
        back = (f"returned {b['returned']} times, on average {_num(b['returned_mean_m'], '{:.1f}')} m before "
                f"{_ci(b['returned_ci'], digits=1)}; stayed {b['stayed']}, not back {b['not_back']}, "
                f"sign not reached {b['no_sign']}")
        endings = ", ".join(f"{k} {v}" for k, v in x["terminations"].items())
        lines.append(f"| {p} | {x['collisions']} {_ci(x['collision_share_ci'], pct=True)} | {x['goal_reached']} / {n} | "
                     f"{_num(x['mean_time_to_goal_s'], '{:.1f}')} {_ci(x['mean_time_to_goal_ci'], digits=1)} | "
                     f"{endings} | {back} |")
    lines += ["", "*R_I6, back in the rightmost lane*: \"returned\" counts the episodes in which the ego left lane "
                  "0 and was back in it for good before the sign (with how far before it, on average), \"stayed\" "
                  "those in which it never left it, \"not back\" those in which it passed the sign outside it, "
                  "\"sign not reached\" those that ended first."]
    cmp = ev.get("comparison")
    if cmp:
        order = " > ".join("=".join(rank) for rank in cmp["order"])
        lines += ["", f"Rule-book comparison ({cmp['rulebook']}: {order}), learned against baseline, episode by "
                      f"episode: **better {cmp['better']}, equal {cmp['equal']}, worse {cmp['worse']}**.", ""]

    t = r.get("truck_and_sign")
    if t:
        lines += ["## Truck and sign", "",
                  "The hand-built scenario the baseline cannot handle: the ego beside a 22 m truck at 20 m/s, the "
                  "no-overtaking zone 60 m ahead.", "",
                  "| planner | ending | R_I6 robustness | R_I6 broken for | R_G1 | R_I2 | back in the rightmost lane |",
                  "|---|---|---|---|---|---|---|"]
        for p, e in t.items():
            back = STATUS[e["lane_status"]] + (f", {e['back_in_lane']:.1f} m before the sign"
                                               if e["back_in_lane"] is not None else "")
            lines.append(f"| {p} | {e['termination']} after {e['duration']:.1f} s | {e['robustness']['R_I6']:+.4f} | "
                         f"{e['violation_s']['R_I6']:.1f} s | {e['robustness']['R_G1']:+.4f} | "
                         f"{e['robustness']['R_I2']:+.4f} | {back} |")
        lines += ["", f"![truck and sign]({figures}/truck_and_sign.png)", ""]

    lines += ["## Heatmaps", "",
              "The ego at every cell of the road grid, heading along the road at 25 m/s, its goal 200 m ahead in "
              "its lane; top: the critic's value V, bottom: the rule body's robustness at that instant (what the "
              "baseline's rule cost sees). Yellow is high, purple low.", ""]
    for rule, h in r["heatmaps"].items():
        lines += [f"### {rule}", "", f"![{rule} heatmap]({figures}/{h['file']})", ""]
        if "fall" in h:
            f = h["fall"]
            lane_text = "; ".join(f"lane {k}: " + ("never" if v["before_sign_m"] is None else
                                                   f"{v['before_sign_m']:.0f} m before the sign")
                                  for k, v in f["lanes"].items())
            lines += [f"Where V starts to fall (by more than {100 * f['threshold']:.0f} % of the left lane's drop of "
                      f"{f['left_lane_drop']:.2f} from its level far before the sign): {lane_text}. The zone, and "
                      "with it the robustness, begins 50 m before the sign. The critic's state sees a sign at most "
                      "100 m ahead, so no fall can begin earlier than that.", ""]
        else:
            lines += [f"{h['traffic']['vehicles']} vehicles in view, {h['traffic']['lanes']} lanes. "
                      f"V in [{h['value_range'][0]:.1f}, {h['value_range'][1]:.1f}], "
                      f"ρ in [{h['robustness_range'][0]:+.3f}, {h['robustness_range'][1]:+.3f}].", ""]

    tm, m = r["timings"], r.get("machine", {})
    lines += ["## Wall times", ""]
    if m:
        lines += [f"On {m['cpu_cores']} CPU cores ({m['processor']}), torch {m['torch']} on {m['torch_threads']} "
                  f"thread(s), numpy {m['numpy']}, Python {m['python']}; a phase kept from an earlier run of the "
                  "same command keeps its measured training time.", ""]
    lines += ["| step | time |", "|---|---|"]
    lines += [f"| {k.removesuffix('_s').replace('_', ' ')} | {_minutes(v)} |" for k, v in tm.items()]
    lines += [""]
    return "\n".join(lines)


def write_markdown(results: dict, path: Path, figures: str = "figures") -> Path:
    write_text(path, markdown(results, figures))
    return Path(path)
