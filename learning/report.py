"""results.md: the experiment's numbers as tables, its figures, and each target met or not.

Written from the same dictionary as results.json, so the page never says what the file does not.
"""

from __future__ import annotations

from pathlib import Path

from stlkit.traffic.files import write_text

RULE_NAMES = {"R_G1": "safe distance", "R_I6": "no overtaking: rightmost lane", "R_I2": "not faster than the left"}
OUTCOME_NAMES = {**RULE_NAMES, "ego_at_fault": "ego-at-fault collisions", "goal": "goal reached",
                 "goal_kept": "goal reached, every rule kept, no ego-at-fault collision"}


def _num(v, fmt: str = "{:.3f}") -> str:
    return "–" if v is None else fmt.format(v)


def _share(x: dict) -> str:
    lo, hi = x["wilson"]
    if x["n"] == 0:
        return "–"
    return f"{x['k']} / {x['n']} ({100 * x['share']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}])"


def _pp(v) -> str:
    return "–" if v is None else f"{100 * v:+.1f}"


def _minutes(seconds) -> str:
    return "–" if seconds is None else f"{seconds / 60:.1f} min"


def command(c: dict) -> str:
    """The command line that reproduces the run."""
    parts = [f"stlkit experiment --out DIR --scenarios {c['scenarios']} --members {c['members']} "
             f"--truck-members {c['truck_members']} "
             f"--steps {c['steps']} --seed {c['seed']} --seeds {','.join(map(str, c['seeds']))} --jobs {c['jobs']}"
             + (f" --backup {c['backup']}" if "backup" in c else "")]
    if c.get("highd"):
        parts.append(f"--highd {Path(c['highd']).name}")
    return " ".join(parts)


def markdown(r: dict, figures: str = "figures") -> str:
    """The page: set-up, targets, the comparison, foresight, truck and sign, training, heatmaps, times."""
    c, s = r["config"], r["summary"]
    seeds = s["seeds"]
    lines = ["# Experiment results", ""]
    source = f"real highD recordings (`{Path(c['highd']).name}`)" if c.get("highd") else "generated highD-format traffic"
    lines += [f"{s['episodes']} held-out episodes, the same for every planner and seed: {source} windows of 40 s "
              "with a no-overtaking sign, and the scenario families that need foresight. "
              f"{len(seeds)} training seeds ({', '.join(seeds)}), {c['steps']} environment steps per critic, critic "
              f"target `{c['target']}`"
              + (f", backup `{c['backup']}`, each rule's critic trained in the training windows and its own families"
                 if "backup" in c else "") + f". Reproduce with `{command(c)}`.", ""]
    lines += ["| kind of episode | train | held out |", "|---|---|---|"]
    lines += [f"| {k} | {v['train']} | {v['held_out']} |" for k, v in r["cases"].items()]
    lines += [""]

    lines += ["## Targets", "", "| target | met | numbers |", "|---|---|---|"]
    lines += [f"| {t['target']} | {'yes' if t['met'] else '**no**'} | {t['detail']} |" for t in r["targets"]]
    lines += [""]

    lines += ["## The planners", "",
              "- **baseline**: today's planner, standard costs plus the immediate rule cost, 2 s horizon;",
              "- **rulebook**: the same, choosing by the rule book first (R_G1 > R_I6 > R_I2), 3 s horizon — the "
              "reference every comparison below is made with;",
              "- **keep_right**: the baseline with a keep-right cost;",
              "- **oracle**: the rule-book planner with an 8 s horizon; it labels the episodes that need foresight;",
              "- **learned**: the rule-book planner (3 s) plus the three critics, each as a cost −w·V, w chosen per "
              "seed on training cases only (w = 0, no critic, allowed): the fewest ego-at-fault collisions, then the "
              "fewest episodes breaking R_G1, R_I6, R_I2, then the fewest goals missed, then the smallest w.", "",
              "Chosen weights: " + ", ".join(f"seed {k}: {v:g}" for k, v in s["weights"].items()) + ".", ""]

    lines += ["## Every planner on the held-out episodes", "",
              "Episodes broken or ended, k / n (share [Wilson 95 %]).", "",
              "| planner | R_G1 | R_I6 | R_I2 | ego-at-fault collisions | other collisions | goal reached | goal reached, "
              "every rule kept |", "|---|---|---|---|---|---|---|---|"]
    for name, x in s["planners"].items():
        columns = ("R_G1", "R_I6", "R_I2", "ego_at_fault", "other_collisions", "goal", "goal_kept")
        lines.append(f"| {name} | " + " | ".join(_share(x[o]) if o in x else "–" for o in columns) + " |")
    lines += [""]

    lines += ["## Learned against the rule-book baseline, paired", "",
              "b: episodes the learned planner breaks (or, for a goal, reaches) and the rule-book baseline does "
              "not; c: the other way round. Exact McNemar p; the difference of shares, learned − rule-book, in "
              "percentage points with a 95 % bootstrap interval over episodes within seeds.", "",
              "| outcome | learned | rule-book | b | c | McNemar p | difference [95 %] | per seed (learned vs rule-book) |",
              "|---|---|---|---|---|---|---|---|"]
    for o, v in s["comparison"].items():
        p = v["pooled"]
        seeds_text = "; ".join(f"{k}: {x['learned']} vs {x['reference']} (p {x['mcnemar_p']:.2g})"
                               for k, x in v["per_seed"].items())
        lines.append(f"| {OUTCOME_NAMES[o]} | {p['learned']} / {p['n']} | {p['reference']} / {p['n']} | {p['b']} | "
                     f"{p['c']} | {p['mcnemar_p']:.3g} | {_pp(p['difference'])} [{_pp(p['difference_ci'][0])}, "
                     f"{_pp(p['difference_ci'][1])}] | {seeds_text} |")
    sp = s["comparison"]["R_I6"]["spread"]
    lines += ["", f"Spread of the learned planner's R_I6 violations across seeds: mean {sp['mean']:.1f}, sd "
                  f"{sp['sd']:.1f}, from {sp['min']} to {sp['max']} of {s['episodes']}.", ""]
    lines += ["Against the other baselines (pooled over seeds, learned vs baseline, McNemar p):", "",
              "| baseline | R_G1 | R_I6 | R_I2 |", "|---|---|---|---|"]
    for name, rules in s["against_other_baselines"].items():
        lines.append(f"| {name} | " + " | ".join(
            f"{v['pooled']['learned']} vs {v['pooled']['reference']} (p {v['pooled']['mcnemar_p']:.2g})"
            for v in rules.values()) + " |")
    lines += [""]

    lines += ["## Episodes that need foresight", "",
              "Those the oracle (8 s) keeps and the rule-book baseline (3 s) breaks; the rule-book baseline keeps "
              "none of them by construction.", "",
              "| rule | episodes | of which kinds | learned keeps (all seeds) | per seed |", "|---|---|---|---|---|"]
    for rule, v in s["foresight_required"].items():
        kinds = ", ".join(f"{k} {n}" for k, n in v["kinds"].items()) or "–"
        per = ", ".join(f"{k}: {n}" for k, n in v["learned_kept_per_seed"].items())
        lines.append(f"| {rule} | {v['episodes']} | {kinds} | {_share(v['learned_kept'])} | {per} |")
    lines += [""]

    lines += ["## By kind of episode", "", "Episodes broken (the rule of the row's kind first), per planner; the "
              "learned planner's count is the mean over seeds.", ""]
    kinds = list(s["by_kind"])
    names = list(next(iter(s["by_kind"].values()))["planners"]) if kinds else []
    lines += ["| kind | n | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for k in kinds:
        row = s["by_kind"][k]
        cells = [" / ".join(_num(row["planners"][n][o], "{:g}") for o in ("R_G1", "R_I6", "R_I2", "ego_at_fault"))
                 for n in names]
        lines.append(f"| {k} | {row['episodes']} | " + " | ".join(cells) + " |")
    lines += ["", "Each cell: R_G1 / R_I6 / R_I2 broken / ego-at-fault collisions.", ""]

    lines += ["## Foresight", "",
              "ROC AUC, for every planning instant t of the rule-book baseline's held-out episodes, of the critic's "
              "−V(s_t) and of the baseline's immediate rule cost, for \"the rule is broken in (t + 3 s, t + 8 s]\" "
              "(`stlkit.learning.foresight`). Windows and families apart.", "",
              "| part | rule | critic AUC, mean of seeds | per seed | baseline AUC | positives per seed |",
              "|---|---|---|---|---|---|"]
    for part, rules in s["foresight"].items():
        for rule, f in rules.items():
            lines.append(f"| {part} | {rule} | {_num(f['critic_auc_mean'])} | "
                         + ", ".join(_num(a) for a in f["critic_auc_per_seed"])
                         + f" | {_num(f['baseline_auc_mean'])} | {', '.join(str(p) for p in f['positives'])} |")
    lines += [""]

    lines += ["## Truck and sign", "",
              "The hand-built scenario: the ego beside a 22 m truck at 20 m/s, the no-overtaking zone 60 m ahead.", "",
              "| seed | " + " | ".join(next(iter(s["truck_and_sign"].values()))) + " |",
              "|---|" + "---|" * len(next(iter(s["truck_and_sign"].values())))]
    for seed, runs in s["truck_and_sign"].items():
        lines.append(f"| {seed} | " + " | ".join(f"{'kept' if v['kept'] else 'broken'} ({v['R_I6']:+.3f})"
                                                 for v in runs.values()) + " |")
    lines += ["", f"![truck and sign]({figures}/truck_and_sign.png)", ""]

    lines += ["## Training", "", "| seed | phase | updates | explained variance (last 10 %) | steps/s | wall time |",
              "|---|---|---|---|---|---|"]
    for seed, v in r["seeds"].items():
        for rule, t in v["training"].items():
            lines.append(f"| {seed} | {rule} | {t['updates']} | {_num(t['late_explained_variance'])} | "
                         f"{_num(t['steps_per_second'], '{:.0f}')} | {_minutes(t['wall_s'])} |")
    lines += [""]

    lines += ["## Heatmaps", "",
              f"The critics of seed {r['shipped_seed']} (those shipped). The ego at every cell of the road grid, "
              "heading along the road at 25 m/s; top: the critic's value V, bottom: the rule body's robustness at "
              "that instant. Yellow is high, purple low.", ""]
    for rule, h in r["heatmaps"].items():
        lines += [f"### {rule}", "", f"![{rule} heatmap]({figures}/{h['file']})", "",
                  f"V in [{h['value_range'][0]:.2f}, {h['value_range'][1]:.2f}], ρ in "
                  f"[{h['robustness_range'][0]:+.3f}, {h['robustness_range'][1]:+.3f}].", ""]

    tm, m = r["timings"], r.get("machine", {})
    lines += ["## Wall times", ""]
    if m:
        lines += [f"On {m['cpu_cores']} CPU cores ({m['processor']}), {m['jobs']} process(es), torch {m['torch']} on "
                  f"{m['torch_threads']} thread(s) each, numpy {m['numpy']}, Python {m['python']}. The times are those "
                  "of the run that computed the stages; *this run* is that of the run that wrote this page."
                  + (" The run was stopped and resumed, so its whole wall time is unknown: *stages in one process* "
                     "is the sum of every stage's own time." if r.get("resumed") else ""), ""]
    lines += ["| step | time |", "|---|---|"]
    lines += [f"| {k.removesuffix('_s').replace('_', ' ')} | {_minutes(v)} |" for k, v in tm.items()]
    lines += ["", "| seed | " + " | ".join(next(iter(s["wall_s"].values()))) + " |",
              "|---|" + "---|" * len(next(iter(s["wall_s"].values())))]
    lines += [f"| {k} | " + " | ".join(_minutes(x) for x in v.values()) + " |" for k, v in s["wall_s"].items()]
    lines += [""]
    return "\n".join(lines)


def write_markdown(results: dict, path: Path, figures: str = "figures") -> Path:
    write_text(path, markdown(results, figures))
    return Path(path)
