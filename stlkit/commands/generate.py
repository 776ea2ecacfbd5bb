"""`stlkit generate OUT_DIR`: synthetic highD recordings from the traffic simulator."""

HELP = "simulate highway traffic and write it as highD recordings (NN_tracks.csv and its meta files)"


def add_arguments(p) -> None:
    p.add_argument("out_dir", metavar="OUT_DIR", help="folder for the recordings (created when missing)")
    p.add_argument("--recordings", type=int, default=1, metavar="K", help="number of recordings, 01 … K (default 1)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed; recording k depends only on (S, k)")
    p.add_argument("--duration", type=float, default=1020.0, metavar="SEC", help="recorded seconds (default 1020)")
    p.add_argument("--lanes", type=int, default=3, metavar="2|3", help="lanes per driving direction (default 3)")
    p.add_argument("--density", type=float, default=12.0, metavar="VEH_PER_KM",
                   help="vehicles per km and lane at the desired speeds (default 12; the road saturates near 16)")
    p.add_argument("--truck-share", type=float, default=0.2, metavar="F", help="share of trucks (default 0.2)")
    p.add_argument("--slow-trucks", type=float, default=0.0, metavar="F",
                   help="share of trucks driving 17-21 m/s, overtaken often (default 0)")
    p.add_argument("--cut-ins", type=float, default=0.0, metavar="F",
                   help="share of cars that cut in closely in front of others (default 0)")
    p.add_argument("--congested-left", type=float, default=None, metavar="SPEED",
                   help="the leftmost lane is a queue at about SPEED m/s (below 16.67: queue, 8.33: slow-moving, "
                        "2.78: congestion)")
    p.add_argument("--hard-braking", type=float, default=0.0, metavar="PER_MIN",
                   help="sudden hard braking events per minute and direction (default 0)")
    p.add_argument("--warm-up", type=float, default=60.0, metavar="SEC",
                   help="seconds simulated before the recording starts, so that it starts in steady traffic "
                        "(default 60)")
    p.add_argument("--force", action="store_true", help="replace recordings that OUT_DIR already holds")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    import sys
    from pathlib import Path

    from stlkit.errors import UsageError
    from stlkit.traffic.generator import GeneratorConfig, generate_recording
    from stlkit.traffic.highd import recording_paths, write_recording

    if not 1 <= args.recordings <= 99:
        raise UsageError(f"--recordings must be in 1 … 99 (two-digit file names), got {args.recordings}")
    try:
        config = GeneratorConfig(duration=args.duration, lanes=args.lanes, density=args.density,
                                 truck_share=args.truck_share, seed=args.seed, slow_trucks=args.slow_trucks,
                                 cut_ins=args.cut_ins, congested_left=args.congested_left,
                                 hard_braking=args.hard_braking, warm_up=args.warm_up)
    except UsageError as err:  # "truck_share must be …" -> "--truck-share must be …"
        name, _, rest = err.message.partition(" ")
        raise UsageError(f"--{name.replace('_', '-')} {rest}") from None
    out = Path(args.out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"OUT_DIR {str(out)!r} exists and is not a folder")
    taken = [p.name for k in range(1, args.recordings + 1) for p in recording_paths(out / f"{k:02d}_tracks.csv")
             if p.exists()]
    if taken and not args.force:
        raise UsageError(f"OUT_DIR {str(out)!r} already holds {', '.join(taken[:3])}"
                         f"{' …' if len(taken) > 3 else ''}; --force replaces them")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"OUT_DIR {str(out)!r}: cannot make the folder: {err.strerror}") from None
    bar = _progress(args.recordings * 2 * (config.warm_up + config.duration), quiet=args.quiet or not sys.stderr.isatty())
    try:
        for k in range(1, args.recordings + 1):
            scenarios = generate_recording(config, k, progress=bar.update if bar else None)
            path = out / f"{k:02d}_tracks.csv"
            write_recording(scenarios, path)
            classes = [c for s in scenarios for c in s.traffic.vehicle_class]
            message = (f"{path}: {len(classes)} vehicles ({classes.count('Car')} cars, {classes.count('Truck')} "
                       f"trucks), {config.duration:g} s, {config.lanes} lanes per direction")
            (bar.write if bar else print)(message)
    finally:
        if bar:
            bar.close()
    return 0


def _progress(total: float, quiet: bool):
    """A tqdm bar over simulated seconds on a terminal, else None."""
    if quiet:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="sim s", unit_scale=False, file=None, leave=False,
                bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} simulated s [{elapsed}<{remaining}]")
