"""`stlkit check PATH`: which rules every vehicle of a recording broke, when, and because of whom."""

HELP = "check every vehicle of a recording (or a folder of them) against the traffic rules"


def add_arguments(p) -> None:
    p.add_argument("path", metavar="PATH", help="NN_tracks.csv (highD), a plain trajectory .csv, or a folder")
    p.add_argument("--rules", action="append", metavar="FILE_OR_DIR",
                   help="a rule file or a folder of them (repeatable; all are merged); the built-in interstate "
                        "rules by default")
    p.add_argument("--rule", action="append", metavar="NAME",
                   help="check only this rule (repeatable). Without it, every rule of every --rules file or "
                        "folder is checked, except where a file or folder declares a rule book: then the rules "
                        "of its first rule book (the built-in rules: R_G1, R_I6, R_I2)")
    p.add_argument("--plugin", action="append", metavar="FILE_OR_MODULE", default=[],
                   help="load Python predicates and signals from this file or module (repeatable); installed "
                        "packages add theirs through the entry-point group stlkit.predicates")
    p.add_argument("--ego", action="append", type=int, metavar="ID", help="check only this vehicle (repeatable)")
    p.add_argument("--direction", type=int, choices=(1, 2), help="only this highD driving direction")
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
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="worker processes for a folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def parse_params(items) -> dict:
    from stlkit.errors import UsageError

    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"--param {item!r}: expected NAME=VALUE, e.g. --param t_c=2.0")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise UsageError(f"--param {item!r}: {value!r} is not a number") from None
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


def with_signs(scenario, zones):
    """The scenario with the given no-overtaking zones added to its road."""
    from dataclasses import replace

    from stlkit.errors import UsageError
    from stlkit.world import Sign

    road = scenario.road
    signs = list(road.signs)
    for x0, x1 in zones:
        for x in (x0,) if x1 is None else (x0, x1):
            if not road.x_min <= x <= road.x_max:
                raise UsageError(f"--no-overtaking: x = {x:g} m lies outside the road section "
                                 f"[{road.x_min:g}, {road.x_max:g}] m")
        signs.append(Sign("no_overtaking", x0))
        if x1 is not None:
            signs.append(Sign("no_overtaking_end", x1))
    return replace(scenario, road=road.with_signs(tuple(signs)))


def make_options(files, **given) -> dict:
    """The options of a check of `files`: every one as `stlkit check` takes it, defaults for the rest."""
    from stlkit.recordings import input_signals

    out = {"rules": None, "rule": None, "ego": None, "direction": None, "zones": [], "params": {},
           "explain": False, "trace": False, "plot": False, "finite": "weak", "plugins": []}
    unknown = set(given) - set(out)
    if unknown:
        raise TypeError(f"unknown check options {sorted(unknown)}")
    return {**out, **given, "signals": input_signals(files)}


def load(options: dict):
    """The rule set of the options, with their plugins, checked against the input's own columns."""
    from stlkit.predicates import REGISTRY
    from stlkit.program import load_rules

    from stlkit.plugins import load_plugins

    registry = load_plugins(options["plugins"], REGISTRY)  # and the installed packages' entry points
    return load_rules(options["rules"] or None, registry=registry, signals=options["signals"])


def check_file(path: str, options: dict, part: tuple[int, int] = (0, 1)) -> dict:
    """Check one recording file, or its `part` = (i, n): every n-th ego from the i-th.

    Runs in a worker process when there are several files or several jobs.
    """
    from stlkit.errors import UsageError
    from stlkit.monitor import check
    from stlkit.recordings import read_scenarios

    rules = load(options)
    scenarios = read_scenarios(path)
    if options["direction"] is not None:
        scenarios = [s for s in scenarios if s.source.get("direction") == options["direction"]]
        if not scenarios:
            raise UsageError(f"{path}: the recording has no vehicles in driving direction {options['direction']}")
    egos = options["ego"]
    if egos:
        known = {int(i) for s in scenarios for i in s.traffic.ids}
        unknown = [e for e in egos if e not in known]
        if unknown:
            raise UsageError(f"{path}: unknown ego id {unknown[0]}; the recording has {len(known)} vehicles")
    results = []
    dt = None
    for scenario in scenarios:
        scenario = with_signs(scenario, options["zones"])
        present = [int(i) for i in scenario.traffic.ids]
        ids = present if not egos else [e for e in egos if e in set(present)]
        ids = ids[part[0]::part[1]]
        if not ids:
            continue
        verdicts = check(scenario, rules, ego=ids, rule_names=options["rule"], params=recording_params(
            scenario, rules, options["params"]), explain=options["explain"], finite=options["finite"])
        for v in verdicts:
            item = v.to_json(with_trace=options["trace"] or options["plot"])
            item["direction"] = scenario.source.get("direction")
            results.append(item)
        dt = scenario.traffic.dt
    return {"source": str(path), "dt": dt, "results": results}


def recording_params(scenario, rules, params: dict) -> dict:
    """The params of one recording: the options', and the speed limit from its recordingMeta when
    the rules have a `speed_limit` param that the options leave alone."""
    params = dict(params)
    limit = scenario.source.get("recording_meta", {}).get("speedLimit", -1)
    if "speed_limit" in rules.params and "speed_limit" not in params and limit and float(limit) > 0:
        params["speed_limit"] = float(limit)
    return params


def run(args) -> int:
    import json
    import sys
    from concurrent.futures import ProcessPoolExecutor

    from stlkit.errors import UsageError
    from stlkit.recordings import recording_files

    from stlkit.report import document, provenance, rows

    if args.jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {args.jobs}")
    files = [str(f) for f in recording_files(args.path)]
    options = make_options(files, rules=args.rules, rule=args.rule, ego=args.ego, direction=args.direction,
                           zones=parse_signs(args.no_overtaking), params=parse_params(args.param),
                           explain=args.explain, trace=args.trace, plot=bool(args.plot), finite=args.finite,
                           plugins=args.plugin)
    rules = validate_rules(options)
    # Work items: each file whole, or, for fewer files than jobs, each file split by ego.
    parts = args.jobs if len(files) < args.jobs else 1
    items = [(f, (i, parts)) for f in files for i in range(parts)]
    show = not args.quiet and sys.stderr.isatty()
    if args.jobs > 1:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            done = pool.map(check_file, [f for f, _ in items], [options] * len(items), [p for _, p in items])
            pieces = list(_progress(done, len(items), show))
    else:
        pieces = [check_file(f, options, p) for f, p in _progress(items, len(items), show)]
    reports = _merge(pieces, options["rule"])
    if args.plot:
        from stlkit.plots import plot_robustness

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


def _merge(pieces: list[dict], rules: list[str]) -> list[dict]:
    """One report per file from the reports of its parts, results ordered by ego as in one run."""
    merged: dict[str, dict] = {}
    for piece in pieces:
        report = merged.setdefault(piece["source"], {"source": piece["source"], "dt": None, "results": []})
        report["dt"] = report["dt"] or piece["dt"]
        report["results"].extend(piece["results"])
    rank = {name: i for i, name in enumerate(rules)}
    for report in merged.values():
        report["results"].sort(key=lambda r: (r["direction"] or 0, r["ego"], rank[r["rule"]]))
    return list(merged.values())


def validate_rules(options) -> "RuleSet":  # noqa: F821
    """Load the rules, and refuse unknown rules and params, before reading any recording."""
    from stlkit.errors import UsageError
    from stlkit.semantics import suggest

    rules = load(options)
    for name in options["rule"] or []:
        if name not in rules.rules:
            raise UsageError(f"unknown rule {name!r} (the rules are {', '.join(rules.rules)}){suggest(name, rules.rules)}")
    known = set(rules.params) | set(rules.registry.default_params())
    for name in options["params"]:
        if name not in known:
            raise UsageError(f"unknown param {name!r} (the params are {', '.join(sorted(known))}){suggest(name, known)}")
    options["rule"] = options["rule"] or rules.default_rules()
    return rules


def _progress(items, total: int, show: bool):
    if not show:
        return items
    from tqdm import tqdm

    return tqdm(items, total=total, unit="part", file=__import__("sys").stderr)


def print_table(report: dict, top: int, explain: bool) -> None:
    results = report["results"]
    egos = {(r["direction"], r["ego"]) for r in results}
    print(f"{report['source']}: {len(egos)} vehicles checked")
    rules = list(dict.fromkeys(r["rule"] for r in results))
    print(f"  {'rule':<8} {'violated':>8} {'unsure':>6} {'of':>6}  worst")
    for rule in rules:
        mine = [r for r in results if r["rule"] == rule]
        bad = [r for r in mine if r["verdict"] == "violated"]
        worst = min(mine, key=lambda r: r["robustness"] if r["robustness"] is not None else 0.0)
        note = (f"{worst['robustness']:+.4f} (ego {worst['ego']}, frame {worst['first_violation_frame']})"
                if bad else f"{worst['robustness']:+.4f} (ego {worst['ego']})")
        unsure = sum(r["verdict"] == "inconclusive" for r in mine)
        print(f"  {rule:<8} {len(bad):>8} {unsure:>6} {len(mine):>6}  {note}")
    bad = sorted((r for r in results if r["verdict"] == "violated"), key=lambda r: r["robustness"])
    if not bad:
        return
    print(f"  violations, worst first ({min(top, len(bad))} of {len(bad)}):")
    print(f"    {'ego':>6} {'rule':<6} {'robustness':>10} {'first':>7} {'t [s]':>8} {'worst':>7}"
          + ("  because of" if explain else ""))
    for r in bad[:top]:
        line = f"    {r['ego']:>6} {r['rule']:<6} {r['robustness']:>+10.4f} {r['first_violation_frame']:>7} " \
               f"{r['first_violation_s']:>8.2f} {r['worst_frame']:>7}"
        culprit = r.get("culprit")
        if explain and culprit:
            who = f"vehicle {culprit['vehicle']}" if culprit["vehicle"] is not None else "-"
            values = ", ".join(f"{k} = {v:+.4f}" for k, v in culprit.get("atoms", {}).items() if v is not None)
            line += f"  {who}: {culprit.get('decided_by')} decided; {values}"
        print(line)
