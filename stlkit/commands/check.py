"""`stlkit check PATH`: which rules every vehicle of a recording broke, when, and because of whom."""

HELP = "check every vehicle of a recording (or a folder of them) against the traffic rules"


def add_arguments(p) -> None:
    p.add_argument("path", metavar="PATH", help="NN_tracks.csv (highD), a plain trajectory .csv, a CommonRoad "
                   "scenario .xml (stlkit[commonroad]), or a folder of them")
    p.add_argument("--rules", action="append", metavar="FILE_OR_DIR",
                   help="a rule file or a folder of them (repeatable; all are merged); the built-in interstate "
                        "rules by default")
    p.add_argument("--rule", action="append", metavar="NAME",
                   help="check only this rule (repeatable). Without it, every rule of every --rules file or "
                        "folder is checked, except where a file or folder declares a rule book: then the rules "
                        "of its first rule book (the built-in rules: R_G1, R_I6, R_I2)")
    p.add_argument("--plugin", action="append", metavar="FILE_OR_MODULE", default=[],
                   help="load Python predicates and signals from this file or module (repeatable); installed "
                        "packages add theirs through the entry-point group stlkit.traffic.predicates")
    p.add_argument("--ego", action="append", type=int, metavar="ID", help="check only this vehicle (repeatable)")
    p.add_argument("--direction", type=_direction, metavar="K", help="only this driving direction (highD: 1 or "
                   "2) or carriageway (CommonRoad: 1, 2, ... in the order of docs/commonroad.md)")
    p.add_argument("--no-overtaking", action="append", metavar="X0[:X1]", default=[],
                   help="a no-overtaking sign at road-frame x = X0 [m], ended by a sign at X1 (repeatable)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", default=[], help="override a rule param")
    p.add_argument("--format", choices=("table", "json", "csv"), default="table",
                   help="table (default); json: the versioned report of docs/formats.md; csv: one row per "
                        "ego and rule")
    p.add_argument("--trace", action="store_true", help="include the robustness at every frame (json)")
    p.add_argument("--finite", choices=("weak", "strong"), default="weak",
                   help="how windows cut off by the end of a track are judged: weak (default) on the frames "
                        "observed, with the verdict 'inconclusive' where only such windows are violated; strong: "
                        "every cut-off obligation counts as broken")
    p.add_argument("--explain", action="store_true",
                   help="at the worst frame of each violation, name the vehicle responsible, the atom that "
                        "decided the robustness, and every atom's value (both sides of a comparison)")
    p.add_argument("--plot", metavar="FILE.png", help="plot each rule's robustness over time for the egos")
    p.add_argument("--top", type=int, default=20, metavar="N", help="violations listed in the table (default 20)")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="worker processes on this machine (at most "
                   "its cores); fewer recordings than jobs are split by ego")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the recordings (or blocks of egos) on the Dask "
                   "cluster whose scheduler is at ADDRESS, e.g. tcp://10.0.0.5:8786; its workers need stlkit and "
                   "the files at the same paths (stlkit[dask])")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _direction(text: str) -> int:
    import argparse

    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a direction number 1, 2, ..., got {text!r}")
    return int(text)


def parse_params(items) -> dict:
    import math

    from stlkit.errors import UsageError

    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"--param {item!r}: expected NAME=VALUE, e.g. --param t_c=2.0")
        try:
            out[name.strip()] = float(value)
            if not math.isfinite(out[name.strip()]):
                raise ValueError(value)
        except ValueError:
            raise UsageError(f"--param {item!r}: {value!r} is not a finite number") from None
    return out


def parse_signs(items) -> list:
    from stlkit.errors import UsageError

    zones = []
    for item in items:
        start, sep, end = item.partition(":")
        try:
            zones.append((float(start), float(end) if sep else None))
        except ValueError:
            raise UsageError(f"--no-overtaking {item!r}: expected X0 or X0:X1 in metres") from None
        if sep and zones[-1][1] <= zones[-1][0]:
            raise UsageError(f"--no-overtaking {item!r}: the end X1 must lie after the sign X0")
    return zones


def run(args) -> int:
    import json
    import os
    import sys

    from stlkit.errors import UsageError
    from stlkit.traffic.batch import make_options, merge, print_table, validate_rules
    from stlkit.traffic.recordings import recording_files
    from stlkit.traffic.report import document, provenance, rows

    cores = os.cpu_count() or 1
    if args.jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {args.jobs}")
    if args.jobs > cores:  # more workers than cores only cost memory
        print(f"stlkit check: --jobs {args.jobs}: using the {cores} cores of this machine", file=sys.stderr)
        args.jobs = cores
    if args.plot:
        from stlkit.traffic.files import check_output

        check_output(args.plot, "--plot", (".png", ".pdf", ".svg", ".jpg", ".jpeg"))
    if args.top < 0:
        raise UsageError(f"--top must be a number of violations, 0 or more, got {args.top}")
    files = [str(f) for f in recording_files(args.path)]
    options = make_options(files, rules=args.rules, rule=args.rule, ego=args.ego, direction=args.direction,
                           zones=parse_signs(args.no_overtaking), params=parse_params(args.param),
                           explain=args.explain, trace=args.trace, plot=bool(args.plot), finite=args.finite,
                           plugins=args.plugin)
    rules = validate_rules(options)
    show = not args.quiet and sys.stderr.isatty()
    if args.scheduler:
        from stlkit.traffic.cluster import check_on_cluster

        pieces = check_on_cluster(args.scheduler, files, options)
    else:
        pieces = _check_here(files, options, args.jobs, show)
    reports = merge(pieces, options["rule"])
    if args.plot:
        from stlkit.traffic.plots import plot_robustness

        plot_robustness(reports, args.plot, egos=args.ego)
        if not args.trace:
            for r in reports:
                for item in r["results"]:
                    item.pop("frames", None), item.pop("trace", None)
    doc = document(reports, provenance(rules, options["rule"], options["params"], args.finite, args.plugin),
                   options["rule"])
    if args.format == "json":
        json.dump(doc, sys.stdout, ensure_ascii=False)
        print()
    elif args.format == "csv":
        import csv

        table = rows(doc)
        writer = csv.DictWriter(sys.stdout, fieldnames=list(table[0]) if table else [], lineterminator="\n")
        writer.writeheader()
        writer.writerows(table)
    else:
        for report in reports:
            print_table(report, args.top, args.explain)
    violated = any(item["verdict"] == "violated" for r in reports for item in r["results"])
    return 1 if violated else 0


def _check_here(files: list[str], options: dict, jobs: int, show: bool) -> list[dict]:
    """Check on this machine, in `jobs` worker processes where there is more than one."""
    from concurrent.futures import ProcessPoolExecutor

    from stlkit.traffic.batch import check_file, work_items

    items = work_items(files, jobs)
    if jobs == 1:
        return [check_file(f, options, p) for f, p in _progress(items, len(items), show)]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        done = pool.map(check_file, [f for f, _ in items], [options] * len(items), [p for _, p in items])
        return list(_progress(done, len(items), show))


def _progress(items, total: int, show: bool):
    if not show:
        return items
    from tqdm import tqdm

    return tqdm(items, total=total, unit="part", file=__import__("sys").stderr)


