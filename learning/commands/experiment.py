"""`stlkit experiment --out DIR`: train the three critics and compare the learned planner with the baseline.

Writes into DIR: `critics/<rule>/` (each training phase's run folder), `figures/` (the curves, the
heatmaps, the truck-and-sign picture), `results.md` and `results.json`. A finished phase found in
DIR is kept, an interrupted one resumes, so an experiment that was stopped can be run again with
the same options. `--ship` then copies the critics into the package, where `stlkit demo` finds them.
"""

HELP = "train the critics of R_I2, R_I6 and R_G1 and compare the learned planner with the baseline on held-out traffic"
EXTRA, REQUIRES = "learning", ("torch", "gymnasium")  # the install extra the command needs, and what it brings


def add_arguments(p) -> None:
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p.add_argument("--scenarios", type=int, default=100, metavar="N",
                   help="40 s windows in all, 20 %% of them held out (default 100)")
    p.add_argument("--highd", metavar="PATH", help="a highD recording or a folder of them, instead of generated traffic")
    p.add_argument("--steps", type=int, default=20000, metavar="N", help="environment steps per training phase "
                                                                         "(default 20000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the whole experiment (default 0)")
    p.add_argument("--threads", type=int, default=1, metavar="N", help="torch threads (default 1)")
    p.add_argument("--ship", action="store_true",
                   help="afterwards, copy the three critics into the package for `stlkit demo`")
    p.add_argument("--ship-only", action="store_true",
                   help="only copy the critics of the finished experiment in DIR into the package")


def run(args) -> int:
    from pathlib import Path

    from stlkit.errors import UsageError

    if args.scenarios < 2:
        raise UsageError(f"--scenarios must be at least 2 (one to train on, one held out), got {args.scenarios}")
    if args.steps < 1:
        raise UsageError(f"--steps must be positive, got {args.steps}")
    if args.seed < 0:
        raise UsageError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.threads < 1:
        raise UsageError(f"--threads must be at least 1, got {args.threads}")
    if args.highd is not None and not Path(args.highd).exists():
        raise UsageError(f"--highd {args.highd}: no such file or folder")

    from stlkit.learning.experiment import SHIPPED, ExperimentConfig, ship
    from stlkit.learning.experiment import run as experiment

    if not args.ship_only:
        config = ExperimentConfig(out=Path(args.out), scenarios=args.scenarios,
                                  highd=Path(args.highd) if args.highd else None, steps=args.steps, seed=args.seed,
                                  threads=args.threads)
        experiment(config, log=lambda line: print(line, flush=True))
    if args.ship or args.ship_only:
        files = ship(Path(args.out))
        size = sum(f.stat().st_size for f in files)
        print(f"shipped {len(files)} files ({size / 1024:.0f} kB) to {SHIPPED}")
    return 0
