"""`stlkit convert IN OUT`: a recording from one format into another (highD, plain CSV, CommonRoad XML).

The output's form says which: `.xml` is a CommonRoad scenario (every carriageway in one file),
`NN_tracks.csv` or a folder is a highD recording (its two meta files beside it), any other
`.csv` a plain trajectory file with its `.road.json` sidecar (one per scenario: with several,
`NAME_K.csv` for direction K).
"""

HELP = "convert a recording between highD, the plain trajectory CSV and CommonRoad XML"


def add_arguments(p) -> None:
    p.add_argument("input", metavar="IN", help="NN_tracks.csv (highD), a plain trajectory .csv, or a CommonRoad .xml")
    p.add_argument("output", metavar="OUT",
                   help="FILE.xml (CommonRoad), NN_tracks.csv or a folder (highD), or FILE.csv (plain)")
    p.add_argument("--direction", type=int, metavar="K", help="convert only this driving direction / carriageway")
    p.add_argument("--force", action="store_true", help="replace output files that already exist")


def outputs(out, scenarios) -> list:
    """What a conversion writes, for the output's form: [(format, path, scenarios, every file it makes)]."""
    from pathlib import Path

    from stlkit.traffic.commonroad import is_commonroad
    from stlkit.traffic.plaincsv import sidecar_path

    path = Path(out)
    if is_commonroad(path):
        return [("commonroad", path, scenarios, [path])]
    if path.is_dir() or str(out).endswith(("/", "\\")) or path.name.endswith("_tracks.csv"):
        if not path.name.endswith("_tracks.csv"):
            number = scenarios[0].source.get("recording_id", 1)
            path = path / f"{int(number) if str(number).isdigit() else 1:02d}_tracks.csv"
        from stlkit.traffic.highd import recording_paths

        return [("highd", path, scenarios, list(recording_paths(path)))]
    if path.suffix.lower() != ".csv":
        from stlkit.errors import UsageError

        raise UsageError(f"OUT {out}: expected FILE.xml (CommonRoad), NN_tracks.csv or a folder (highD), or FILE.csv "
                         "(plain)")
    if len(scenarios) == 1:
        return [("plain", path, scenarios, [path, sidecar_path(path)])]
    found = []
    for k, s in enumerate(scenarios, start=1):
        p = path.with_name(f"{path.stem}_{s.source.get('direction') or k}{path.suffix}")
        found.append(("plain", p, [s], [p, sidecar_path(p)]))
    return found


def run(args) -> int:
    from pathlib import Path

    from stlkit.errors import UsageError
    from stlkit.traffic.recordings import read_scenarios, recording_files

    files = recording_files(args.input)
    if len(files) != 1 or Path(args.input).is_dir():
        raise UsageError(f"IN {args.input}: give one recording file, not a folder")
    scenarios = read_scenarios(files[0])
    if args.direction is not None:
        scenarios = [s for s in scenarios if s.source.get("direction") == args.direction]
        if not scenarios:
            raise UsageError(f"{args.input}: the recording has no driving direction {args.direction}")
    plan = outputs(args.output, scenarios)
    taken = [str(p) for *_, paths in plan for p in paths if p.exists()]
    if taken and not args.force:
        raise UsageError(f"OUT {args.output}: {', '.join(taken[:3])}{' …' if len(taken) > 3 else ''} already "
                         "exist(s); --force replaces them")
    for kind, path, group, _ in plan:
        if not path.parent.is_dir():
            path.parent.mkdir(parents=True, exist_ok=True)
        if kind == "commonroad":
            from stlkit.traffic.commonroad import write_commonroad

            write_commonroad(group, path, force=True)  # refused above unless --force
        elif kind == "highd":
            from stlkit.traffic.highd import write_recording

            write_recording(group, path)
        else:
            from stlkit.traffic.plaincsv import write_plain

            write_plain(group[0], path)
        vehicles = sum(int((s.traffic.count > 0).sum()) for s in group)
        print(f"{path}: {vehicles} vehicles, {len(group)} {'scenario' if len(group) == 1 else 'scenarios'} "
              f"({kind})")
    return 0
