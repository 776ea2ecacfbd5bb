"""`stlkit demo`: the whole toolkit in a few minutes, from a generated recording to the learned planner.

1. generates a 40 s highD-format recording and writes its three files;
2. checks every vehicle of it against the interstate rules, with a no-overtaking sign, and lists the
   worst offenders with what caused each violation (`stlkit check --explain`);
3. drives today's baseline and the learned planner (the critics shipped in the package on the
   rule-book planner, as the experiment built it) on windows that were held out of their
   training, and compares them rule by rule;
4. writes the critics' heatmaps and the truck-and-sign picture.
"""

HELP = "a tour in a few minutes: generate traffic, check it against the rules, compare the baseline and the learned planner"
EXTRA, REQUIRES = "learning", ("torch", "gymnasium")  # the install extra the command needs, and what it brings


def add_arguments(p) -> None:
    p.add_argument("--out", metavar="DIR", default="out/demo", help="output folder (default: out/demo)")
    p.add_argument("--episodes", type=int, default=20, metavar="N",
                   help="held-out windows of the experiment the critics come from to drive with each planner "
                        "(default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the generated recording (default 0)")


SIGN_X = 250.0  # [m] the no-overtaking sign of the checked recording
DURATION = 40.0  # [s] of the generated recording: every vehicle of it is checked in about 10 s
OTHER_SEED = 1  # of generated windows for critics that were trained on highD recordings


def run(args) -> int:
    import json
    import time
    from pathlib import Path

    from stlkit.errors import UsageError

    if args.episodes < 0:
        raise UsageError(f"--episodes must be a non-negative integer, got {args.episodes}")
    if args.seed < 0:
        raise UsageError(f"--seed must be a non-negative integer, got {args.seed}")
    start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    recording = _generate(out, args.seed)
    _check(recording)

    import torch

    torch.set_num_threads(1)
    from stlkit.learning.experiment import SHIPPED, heatmaps, load_critics, ordinary, planners, truck_and_sign

    folders = {rule: SHIPPED / rule for rule in ("R_I2", "R_I6", "R_G1")}
    if not all((f / "critic.pt").exists() for f in folders.values()):
        raise UsageError(f"no critics are shipped in {SHIPPED}; run `stlkit experiment --out DIR --ship` first")
    critics = load_critics(folders)
    meta = json.loads((SHIPPED / "experiment.json").read_text())
    pl = planners(critics, meta["critic_weight"])
    held = _held_out(meta, args.episodes)
    if held:
        _compare(pl, [(w.index, s) for w, s in held])

    print("\n== 4. Pictures")
    truck = truck_and_sign(pl, out)
    for name, e in truck.items():
        print(f"  truck and sign, {name:>8}: {e['termination']}, R_I6 robustness {e['robustness']['R_I6']:+.4f}"
              + (f", back in the rightmost lane {e['back_in_lane']:.0f} m before the sign" if e["back_in_lane"] else ""))
    scenarios = ordinary(held) if held else [_any_window()]
    maps = heatmaps({rule: cost.critic for rule, cost in critics.items()}, scenarios, out)
    fall = maps["R_I6"]["fall"]["lanes"]
    print("  R_I6 value starts to fall: " + ", ".join(
        f"lane {k} " + ("never" if v["before_sign_m"] is None else f"{v['before_sign_m']:.0f} m before the sign")
        for k, v in fall.items()))
    for name in ["truck_and_sign.png"] + [m["file"] for m in maps.values()]:
        print(f"  wrote {out / name}")
    print(f"\ndone in {time.perf_counter() - start:.0f} s")
    return 0


def _generate(out, seed: int):
    from stlkit.traffic.generator import GeneratorConfig, generate_recording
    from stlkit.traffic.highd import write_recording

    print("== 1. A synthetic highD recording")
    config = GeneratorConfig(duration=DURATION, lanes=3, density=14.0, slow_trucks=0.6, cut_ins=0.2, hard_braking=2.0,
                             seed=seed)
    scenarios = generate_recording(config)
    path = out / "recording" / "01_tracks.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_recording(scenarios, path)
    n = sum(s.traffic.num_vehicles for s in scenarios)
    print(f"  {path}: {n} vehicles, {DURATION:.0f} s, 3 lanes per direction, slow trucks, close cut-ins, hard braking")
    return path


def _check(path) -> None:
    from stlkit.traffic.batch import check_file, make_options, print_table, validate_rules

    print(f"\n== 2. Every vehicle against the rules (no-overtaking sign at x = {SIGN_X:.0f} m)")
    print(f"   stlkit check {path} --no-overtaking {SIGN_X:.0f} --explain --top 8")
    options = make_options([path], zones=[(SIGN_X, None)], explain=True)
    validate_rules(options)
    report = check_file(str(path), options)
    print_table(report, top=8, explain=True)


def _held_out(meta: dict, count: int) -> list:
    """The first `count` windows that the shipped critics' experiment (`meta`) held out of training."""
    from stlkit.learning.experiment_set import generated, plan_windows

    if count == 0:
        return []
    if meta["highd"]:  # critics trained on real recordings have seen no generated window
        seed, total, chosen = OTHER_SEED, max(count, 2), set(range(count))
    else:
        seed, total = meta["seed"], meta["scenarios"]
        chosen = {w.index for w in plan_windows(total, seed, held_out=meta["held_out"]) if w.held_out}
        chosen = set(sorted(chosen)[:count])
    print(f"\n== 3. Baseline and learned planner (critics as -{meta['critic_weight']:g}·V) on {len(chosen)} "
          f"held-out windows (seed {seed}, of {total} windows)")
    sset = generated(total, seed, only=lambda w: w.index in chosen, held_out=meta.get("held_out", 0.2))
    return list(zip(sset.windows, sset.scenarios))


def _any_window():
    from stlkit.learning.experiment_set import generated

    return generated(2, 0, only=lambda w: w.held_out).scenarios[0]


def _compare(pl: dict, held: list) -> None:
    from stlkit.learning.evaluation import RULES, evaluate

    ev = evaluate(pl, held, progress=lambda line: print("  " + line))
    n = len(held)
    print(f"\n  {'planner':<9}" + "".join(f"{r + ' broken':>13}" for r in RULES)
          + f"{'collisions':>12}{'goal':>7}{'time to goal':>14}")
    for name, s in ev.summaries.items():
        t = s["mean_time_to_goal_s"]
        print(f"  {name:<9}" + "".join(f"{s['rules'][r]['violations']:>9} / {n}" for r in RULES)
              + f"{s['collisions']:>12}{s['goal_reached']:>7}{t:>12.1f} s")
    c = ev.comparison
    print(f"  by the rule book (R_G1 > R_I6 > R_I2), the learned planner is better in {c['better']}, "
          f"equal in {c['equal']} and worse in {c['worse']} of {n} episodes")
