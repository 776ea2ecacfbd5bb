"""`stlkit experiment --out DIR`: train the critics over several seeds and compare the learned planner with the baselines.

Writes into DIR: `seeds/<seed>/critics/<rule>/` (each training phase's run folder) and
`seeds/<seed>/result.json`, `baselines/` (the baselines' episodes), `figures/`, `results.md` and
`results.json`. Every finished stage found in DIR is kept and an interrupted training phase
resumes, so an experiment that was stopped can be run again with the same options. `--ship` then
copies the critics of the seed that did best on the training cases, and its learned planner, into
the package, where `stlkit demo` and `stlkit simulate --critic shipped` find them.
"""

HELP = "train the critics of R_I2, R_I6 and R_G1 over several seeds and compare the learned planner with the baselines"
EXTRA, REQUIRES = "learning", ("torch", "gymnasium")  # the install extra the command needs, and what it brings


def add_arguments(p) -> None:
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p.add_argument("--scenarios", type=int, default=240, metavar="N",
                   help="40 s windows of traffic in all, half of them held out (default 240)")
    p.add_argument("--members", type=int, default=60, metavar="N",
                   help="cases of each scenario family but truck-and-sign, half of them held out (default 60)")
    p.add_argument("--truck-members", type=int, default=180, metavar="N",
                   help="cases of the truck-and-sign family, half of them held out (default 180)")
    p.add_argument("--highd", metavar="PATH", help="a highD recording or a folder of them, instead of generated traffic")
    p.add_argument("--steps", type=int, default=20000, metavar="N", help="environment steps per training phase "
                                                                         "(default 20000)")
    p.add_argument("--backup", choices=("best", "policy"), default="best",
                   help="what each critic's value backs up: the best of the planner's candidates (default) or the "
                        "returns of the planner that drives (TD(lambda))")
    p.add_argument("--seed", type=int, default=0, help="seed of the episodes (default 0)")
    p.add_argument("--seeds", default="0,1,2,3,4", metavar="S,S,...", help="training seeds (default 0,1,2,3,4)")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="processes (default 1)")
    p.add_argument("--threads", type=int, default=1, metavar="N", help="torch threads per process (default 1)")
    p.add_argument("--ship", action="store_true",
                   help="afterwards, copy the critics of the seed that did best on the training cases into the "
                        "package for `stlkit demo` and `stlkit simulate --critic shipped`")
    p.add_argument("--ship-only", action="store_true",
                   help="only copy the critics of the finished experiment in DIR into the package")


def seeds(text: str) -> tuple[int, ...]:
    """The training seeds from "0,1,2": distinct non-negative integers, at least one."""
    from stlkit.errors import UsageError

    try:
        values = tuple(int(s) for s in text.split(","))
    except ValueError:
        raise UsageError(f"--seeds takes non-negative integers separated by commas, got {text!r}") from None
    if not values or min(values) < 0 or len(set(values)) != len(values):
        raise UsageError(f"--seeds takes distinct non-negative integers separated by commas, got {text!r}")
    return values


def run(args) -> int:
    from pathlib import Path

    from stlkit.errors import UsageError

    if args.scenarios < 2:
        raise UsageError(f"--scenarios must be at least 2 (one to train on, one held out), got {args.scenarios}")
    for name in ("members", "truck_members"):
        if getattr(args, name) < 0:
            raise UsageError(f"--{name.replace('_', '-')} must be a non-negative integer, got {getattr(args, name)}")
    if args.steps < 1:
        raise UsageError(f"--steps must be positive, got {args.steps}")
    if args.seed < 0:
        raise UsageError(f"--seed must be a non-negative integer, got {args.seed}")
    for name in ("threads", "jobs"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name} must be at least 1, got {getattr(args, name)}")
    if args.highd is not None and not Path(args.highd).exists():
        raise UsageError(f"--highd {args.highd}: no such file or folder")
    training_seeds = seeds(args.seeds)

    from stlkit.learning.experiment import SHIPPED, ExperimentConfig, ship
    from stlkit.learning.experiment import run as experiment

    if not args.ship_only:
        config = ExperimentConfig(out=Path(args.out), scenarios=args.scenarios, members=args.members,
                                  truck_members=args.truck_members,
                                  highd=Path(args.highd) if args.highd else None, steps=args.steps, seed=args.seed, backup=args.backup,
                                  seeds=training_seeds, jobs=args.jobs, threads=args.threads)
        experiment(config, log=lambda line: print(line, flush=True))
    if args.ship or args.ship_only:
        files = ship(Path(args.out))
        size = sum(f.stat().st_size for f in files)
        print(f"shipped {len(files)} files ({size / 1024:.0f} kB) to {SHIPPED}")
    return 0
