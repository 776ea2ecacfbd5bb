"""`stlkit foresight --out DIR`: how well each shipped critic foresees violations beyond the baseline's horizon.

Drives the baseline planner on held-out windows and the truck-and-sign family, and prints per rule
the ROC AUC of the critic's −V(s_t) and of the baseline's rule cost at t for "the rule is broken in
(t + H, t + H + 5 s]", with episode-bootstrap intervals and their paired difference
(`stlkit.learning.foresight`). Writes DIR/foresight.json with every number and the command line.

Until the entry point is registered: `python -m stlkit.learning.commands.foresight --out DIR`.
"""

HELP = "ROC AUC of the shipped critics and of the baseline's rule cost for violations beyond the planning horizon"
EXTRA, REQUIRES = "learning", ("torch", "gymnasium")  # the install extra the command needs, and what it brings

HORIZON = (0.5, 10.0)  # [s] the horizons accepted: at least one replanning interval, as `stlkit simulate`


def add_arguments(p) -> None:
    p.add_argument("--episodes", type=int, default=40, metavar="N",
                   help="held-out windows to drive (default 40; 20 with --seed 0 are those the shipped critics' "
                        "experiment held out)")
    p.add_argument("--seed", type=int, default=0, help="seed of the scenario set and of the bootstrap (default 0)")
    p.add_argument("--horizon", type=float, default=2.0, metavar="SEC",
                   help=f"the baseline's planning horizon H [s], a multiple of 0.1 in [{HORIZON[0]:g}, "
                        f"{HORIZON[1]:g}] (default 2)")
    p.add_argument("--critics", metavar="DIR", help="measure these critics instead of the shipped ones: a folder "
                   "with the `stlkit train` run folders R_I2, R_I6 and R_G1")
    p.add_argument("--out", metavar="DIR", default="out/foresight", help="output folder (default: out/foresight)")


def run(args) -> int:
    import json
    import math
    import shlex
    import sys
    import time
    from pathlib import Path

    from stlkit.errors import UsageError

    if args.episodes < 1:
        raise UsageError(f"--episodes must be at least 1, got {args.episodes}")
    if args.seed < 0:
        raise UsageError(f"--seed must be a non-negative integer, got {args.seed}")
    h = args.horizon
    if not (math.isfinite(h) and HORIZON[0] - 1e-9 <= h <= HORIZON[1] + 1e-9 and abs(h * 10 - round(h * 10)) < 1e-6):
        raise UsageError(f"--horizon must be a multiple of 0.1 s in [{HORIZON[0]:g}, {HORIZON[1]:g}] s, got {h!r}")

    import torch

    torch.set_num_threads(1)
    from stlkit.learning import foresight
    from stlkit.learning.experiment import SHIPPED, _plain, load_critics
    from stlkit.traffic.files import write_text

    home = Path(args.critics) if args.critics else SHIPPED
    folders = {rule: home / rule for rule in ("R_I2", "R_I6", "R_G1")}
    if not all((f / "critic.pt").exists() for f in folders.values()):
        if args.critics:
            raise UsageError(f"--critics {home}: expected the run folders R_I2, R_I6 and R_G1 of `stlkit train`, "
                             "each with its critic.pt")
        raise UsageError(f"no critics are shipped in {SHIPPED}; run `stlkit experiment --out DIR --ship` first")
    # The shipped critics trained on the experiment's windows, which the held-out windows must avoid;
    # critics of `stlkit train` drove in traffic of their own.
    meta = json.loads((SHIPPED / "experiment.json").read_text()) if not args.critics else {}
    critics = {rule: cost.critic for rule, cost in load_critics(folders).items()}
    start = time.perf_counter()
    config = foresight.ForesightConfig(episodes=args.episodes, seed=args.seed, horizon=round(h * 10) / 10)
    trained = foresight.training_seeds(meta) if meta else set()
    result = foresight.run(config, critics, trained, log=lambda line: print(line, flush=True))
    wall = time.perf_counter() - start

    command = " ".join(shlex.quote(a) for a in ["stlkit", "foresight", *sys.argv[1:]])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    origin = {k: meta.get(k) for k in ("scenarios", "steps", "seed", "highd", "critic_weight")}
    report = {"command": command, "argv": sys.argv, "critics": {"folder": str(home), "experiment": origin},
              **result.to_json(), "wall_s": wall}
    write_text(out / "foresight.json", json.dumps(_plain(report), indent=1) + "\n")

    titles = {"held_out": "held-out windows", "truck_and_sign": "truck-and-sign family"}
    for part, rules in result.results.items():
        n = rules["R_I6"]["episodes"] if "R_I6" in rules else 0
        print(f"\n{titles.get(part, part)} ({n} episodes with kept instants), H = {config.horizon:g} s, "
              f"event in (t + H, t + H + {config.window:g} s]")
        print(foresight.table(rules))
        print("the same, over the pairs within one episode only (clock: the instant's time since the start):")
        print(foresight.within_table(rules))
    held = result.results["held_out"]
    verdicts = [f"{r} critic AUC {held[r].get('critic', {}).get('auc', math.nan):.3f} (target >= {t:g}: "
                f"{'met' if held[r]['target']['met'] else 'NOT met'})" for r, t in foresight.TARGETS.items()]
    print("\non the held-out windows: " + "; ".join(verdicts))
    print(f"wrote {out / 'foresight.json'} ({wall:.0f} s)")
    return 0


if __name__ == "__main__":  # before the entry point is registered: the CLI's handling of errors
    import argparse
    import sys

    from stlkit.errors import StlError

    parser = argparse.ArgumentParser(prog="stlkit foresight", description=HELP)
    add_arguments(parser)
    try:
        sys.exit(run(parser.parse_args()))
    except StlError as err:
        print(f"stlkit foresight: error: {err}", file=sys.stderr)
        sys.exit(2)
