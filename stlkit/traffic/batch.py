"""Checking recordings as `stlkit check` does: its options, the rules with their plugins, one
recording (or a share of its egos, for a worker process), the merged reports, and the table.

The command (`stlkit.commands.check`) parses the arguments and runs this; the demo and the
closed-loop simulation use it too.
"""

from __future__ import annotations

from stlkit.lang.program import RuleSet

__all__ = ["with_signs", "make_options", "load", "validate_rules", "check_file", "recording_params", "merge",
           "print_table"]


def with_signs(scenario, zones):
    """The scenario with the given no-overtaking zones added to its road."""
    from dataclasses import replace

    from stlkit.errors import UsageError
    from stlkit.traffic.world import Sign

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
    from stlkit.traffic.recordings import input_signals

    out = {"rules": None, "rule": None, "ego": None, "direction": None, "zones": [], "params": {},
           "explain": False, "trace": False, "plot": False, "finite": "weak", "plugins": []}
    unknown = set(given) - set(out)
    if unknown:
        raise TypeError(f"unknown check options {sorted(unknown)}")
    return {**out, **given, "signals": input_signals(files)}


def load(options: dict):
    """The rule set of the options, with their plugins, checked against the input's own columns."""
    from stlkit.traffic.plugins import load_plugins
    from stlkit.traffic.predicates import REGISTRY
    from stlkit.traffic.rulefiles import load_rules

    registry = load_plugins(options["plugins"], REGISTRY)  # and the installed packages' entry points
    return load_rules(options["rules"] or None, registry=registry, signals=options["signals"])


def validate_rules(options) -> RuleSet:
    """Load the rules, and refuse unknown rules and params, before reading any recording."""
    from stlkit.errors import UsageError
    from stlkit.lang.semantics import suggest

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


def work_items(files: list[str], workers: int) -> list[tuple[str, tuple[int, int]]]:
    """(file, part) to check: each file whole, or, for fewer files than workers, each split into
    parts of every n-th ego, so that every worker has work."""
    parts = max(1, workers // len(files)) if len(files) < workers else 1
    return [(f, (i, parts)) for f in files for i in range(parts)]


def check_file(path: str, options: dict, part: tuple[int, int] = (0, 1)) -> dict:
    """Check one recording file, or its `part` = (i, n): every n-th ego from the i-th.

    Runs in a worker process when there are several files or several jobs.
    """
    from stlkit.errors import UsageError
    from stlkit.traffic.monitor import check
    from stlkit.traffic.recordings import read_scenarios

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


def merge(pieces: list[dict], rules: list[str]) -> list[dict]:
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
