#!/usr/bin/env python
"""A small mutation pass over the numbers and conditions the results rest on (no mutmut).

Each mutant is one exact piece of text in one file and its replacement: a rule param in the rule
files, a robustness scale or a term of a traffic predicate, the LeftOf edge feature of the state
graph, the heatmap's fall threshold, a target of the experiment. For each, the script writes the
mutant into the file in place, runs the tests named for it (`pytest -x -q -p no:cacheprovider`,
OMP_NUM_THREADS=1, with a timeout), writes the original text back, and records whether the tests
failed (killed) or passed (survived).

Safety: the original text of a file is held in memory and written back in a `finally`, also on
Ctrl-C or SIGTERM; a mutant is applied only when its original text occurs exactly once in the file
as it is at that moment (others may have uncommitted changes: the file is read afresh, never reset
from git). The test runs write no bytecode, and every write gives the file a new modification
second, so that no cached .pyc of one version can pass for another.

    .venv/bin/python scripts/mutants.py                # every mutant, then the table
    .venv/bin/python scripts/mutants.py --list         # the mutants and their tests
    .venv/bin/python scripts/mutants.py -k R_I6 -k FALL  # only those whose name contains one of these
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

BOUNDARIES = "tests/traffic/test_predicate_boundaries.py"
RULES = "tests/traffic/test_rules.py"
EDGES = "tests/learning/test_graph_edges.py"
GRAPH = "tests/learning/test_graph.py"
UNITS = "tests/learning/test_experiment_units.py"
REWARDS = "tests/learning/test_rewards.py"
TD = "tests/learning/test_td.py"
OUTCOMES = "tests/learning/test_outcomes.py"
STATS = "tests/learning/test_stats.py"

INTERSTATE = "rules/interstate.stl"
OPTIONAL = "rules/optional.stl"
PREDICATES = "stlkit/traffic/predicates.py"


@dataclass(frozen=True)
class Mutant:
    name: str
    file: str  # relative to the repository root
    original: str  # exact text, which must occur exactly once in the file
    replacement: str
    tests: tuple[str, ...]  # pytest node ids or files


MUTANTS = [
    # ---------------------------------------------------------------- rule params (rules/*.stl)
    Mutant("dv_slightly 5.55 -> 8.0", INTERSTATE, "param dv_slightly = 5.55 m/s", "param dv_slightly = 8.0 m/s",
           (BOUNDARIES,)),
    Mutant("v_queue 16.67 -> 10.0", INTERSTATE, "param v_queue = 16.67 m/s", "param v_queue = 10.0 m/s",
           (BOUNDARIES,)),
    Mutant("v_congestion 2.78 -> 3.5", INTERSTATE, "param v_congestion = 2.78 m/s", "param v_congestion = 3.5 m/s",
           (BOUNDARIES,)),
    Mutant("v_slow_moving 8.33 -> 10.0", INTERSTATE, "param v_slow_moving = 8.33 m/s",
           "param v_slow_moving = 10.0 m/s", (BOUNDARIES,)),
    Mutant("a_min -10.5 -> -8.0", INTERSTATE, "param a_min = -10.5", "param a_min = -8.0", (BOUNDARIES,)),
    Mutant("a_min -10.5 -> -12.0", INTERSTATE, "param a_min = -10.5", "param a_min = -12.0", (BOUNDARIES,)),
    Mutant("t_react 0.4 -> 0.5", INTERSTATE, "param t_react = 0.4 s", "param t_react = 0.5 s", (BOUNDARIES,)),
    Mutant("detection_range 50 -> 60", INTERSTATE, "param detection_range = 50 m", "param detection_range = 60 m",
           (BOUNDARIES, UNITS)),
    Mutant("t_c 3.0 -> 2.0 (R_G1's cut-in grace)", INTERSTATE, "param t_c = 3.0 s", "param t_c = 2.0 s", (RULES,)),
    Mutant("in_queue_of_vehicles exists>=3 -> exists>=2", INTERSTATE,
           "def in_queue_of_vehicles(x) := exists>=3 y", "def in_queue_of_vehicles(x) := exists>=2 y", (BOUNDARIES,)),
    Mutant("a_abrupt -2.0 -> -3.0", OPTIONAL, "param a_abrupt = -2.0", "param a_abrupt = -3.0", (BOUNDARIES,)),
    Mutant("speed_limit 36.11 -> 40.0", OPTIONAL, "param speed_limit = 36.11", "param speed_limit = 40.0",
           (BOUNDARIES,)),
    # ---------------------------------------------------------------- scales (predicates.py)
    Mutant("LONGITUDINAL 200 -> 250", PREDICATES, "LONGITUDINAL = 200.0", "LONGITUDINAL = 250.0", (BOUNDARIES,)),
    Mutant("LATERAL 20 -> 25", PREDICATES, "LATERAL = 20.0", "LATERAL = 25.0", (BOUNDARIES,)),
    Mutant("SPEED 69.44 -> 80", PREDICATES, "SPEED = 69.44", "SPEED = 80.0", (BOUNDARIES,)),
    Mutant("ACCELERATION 10.5 -> 12", PREDICATES, "ACCELERATION = 10.5", "ACCELERATION = 12.0", (BOUNDARIES,)),
    Mutant("ANGLE pi -> 2 pi", PREDICATES, "ANGLE = np.pi", "ANGLE = 2 * np.pi", (BOUNDARIES,)),
    # ---------------------------------------------------------------- predicate formulas (predicates.py)
    Mutant("in_same_lane: min -> max", PREDICATES,
           "return np.minimum(dist_to_lanes(a, lo_b, hi_b), dist_to_lanes(b, lo_a, hi_a))",
           "return np.maximum(dist_to_lanes(a, lo_b, hi_b), dist_to_lanes(b, lo_a, hi_a))", (BOUNDARIES,)),
    Mutant("dist_to_lanes: drop left(v) - lo", PREDICATES, "return np.minimum(hi - right(v), left(v) - lo)",
           "return hi - right(v)", (BOUNDARIES,)),
    Mutant("single_lane: drop right(a) - right bound", PREDICATES,
           "return np.minimum(b[lane + 1] - left(a), right(a) - b[lane])", "return b[lane + 1] - left(a)",
           (BOUNDARIES,)),
    Mutant("in_front_of: rear(b) - front(a) -> front(b) - rear(a)", PREDICATES,
           "return scaled(rear(b) - front(a), LONGITUDINAL)", "return scaled(front(b) - rear(a), LONGITUDINAL)",
           (BOUNDARIES,)),
    Mutant("keeps_safe_distance: drop the leader's braking distance", PREDICATES, " - b.vx ** 2 / brake", "",
           (BOUNDARIES,)),
    Mutant("cut_in: drop -single_lane", PREDICATES,
           "np.minimum(np.minimum(-single_lane(ctx, a), in_same_lane(ctx, a, b)), towards)",
           "np.minimum(in_same_lane(ctx, a, b), towards)", (BOUNDARIES,)),
    Mutant("cut_in: drop in_same_lane", PREDICATES,
           "np.minimum(np.minimum(-single_lane(ctx, a), in_same_lane(ctx, a, b)), towards)",
           "np.minimum(-single_lane(ctx, a), towards)", (BOUNDARIES,)),
    Mutant("cut_in: towards only from the left (drop the second branch)", PREDICATES,
           "towards = np.maximum(np.minimum(lateral, heading), np.minimum(-lateral, -heading))",
           "towards = np.minimum(lateral, heading)", (BOUNDARIES,)),
    Mutant("cut_in: towards max -> min", PREDICATES,
           "towards = np.maximum(np.minimum(lateral, heading), np.minimum(-lateral, -heading))",
           "towards = np.minimum(np.minimum(lateral, heading), np.minimum(-lateral, -heading))", (BOUNDARIES,)),
    Mutant("cut_in: ignore the heading", PREDICATES,
           "np.maximum(np.minimum(lateral, heading), np.minimum(-lateral, -heading))",
           "np.maximum(lateral, -lateral)", (BOUNDARIES,)),
    Mutant("left_of: drop the lateral condition", PREDICATES, "return np.minimum(side, overlap)", "return overlap",
           (BOUNDARIES,)),
    Mutant("left_of: overlap min -> max", PREDICATES,
           "overlap = np.minimum(scaled(front(b) - rear(a), LONGITUDINAL), scaled(front(a) - rear(b), LONGITUDINAL))",
           "overlap = np.maximum(scaled(front(b) - rear(a), LONGITUDINAL), scaled(front(a) - rear(b), LONGITUDINAL))",
           (BOUNDARIES,)),
    Mutant("left_of: right(a) - left(b) -> left(a) - right(b)", PREDICATES,
           "side = scaled(right(a) - left(b), LATERAL)", "side = scaled(left(a) - right(b), LATERAL)", (BOUNDARIES,)),
    Mutant("no_overtaking_sign: drop the zone's end", PREDICATES, "np.minimum(a.x - start, end - a.x)",
           "(a.x - start)", (BOUNDARIES,)),
    Mutant("drives_with_slightly_higher_speed: drop dv >= 0", PREDICATES,
           'np.minimum(dv, ctx.params["dv_slightly"] - dv)', '(ctx.params["dv_slightly"] - dv)', (BOUNDARIES,)),
    Mutant("brakes_abruptly_relative: drop the leader's acceleration", PREDICATES, "(a.ax - b.ax)", "(a.ax)",
           (BOUNDARIES,)),
    # ---------------------------------------------------------------- the state graph (learning/graph.py)
    Mutant("LeftOf: drop the lateral condition", "learning/graph.py",
           "left_of = beside & (tj[5] - ti[5] >= ti[7] + tj[7])", "left_of = beside", (EDGES,)),
    Mutant("LeftOf: >= -> >", "learning/graph.py", "left_of = beside & (tj[5] - ti[5] >= ti[7] + tj[7])",
           "left_of = beside & (tj[5] - ti[5] > ti[7] + tj[7])", (EDGES,)),
    Mutant("LeftOf: beside <= -> <", "learning/graph.py", "beside = np.abs(tj[4] - ti[4]) <= ti[6] + tj[6]",
           "beside = np.abs(tj[4] - ti[4]) < ti[6] + tj[6]", (EDGES,)),
    Mutant("SameLane: a lane in common -> overlap by a lane more", "learning/graph.py",
           "same_lane = np.maximum(ti[8], tj[8]) <= np.minimum(ti[9], tj[9])",
           "same_lane = np.maximum(ti[8], tj[8]) < np.minimum(ti[9], tj[9])", (GRAPH,)),
    # ---------------------------------------------------------------- heatmap (learning/heatmap.py)
    Mutant("heatmap FALL 0.1 -> 0.6", "learning/heatmap.py", "FALL = 0.1", "FALL = 0.6", (UNITS,)),
    Mutant("heatmap FALL 0.1 -> 0.12", "learning/heatmap.py", "FALL = 0.1", "FALL = 0.12", (UNITS,)),
    Mutant("graph SIGN_RANGE 250 -> 200", "learning/graph.py", "SIGN_RANGE = 250.0", "SIGN_RANGE = 200.0", (GRAPH,)),
    Mutant("fall_start: the drop measured past the sign too", "learning/heatmap.py",
           "left = value[rows[-1]][before]", "left = value[rows[-1]]", (UNITS,)),
    # ---------------------------------------------------------------- the experiment's comparison and choice
    Mutant("non-inferiority margin 2 -> 3 pp", "learning/outcomes.py", "MARGIN = 0.02", "MARGIN = 0.03", (OUTCOMES,)),
    Mutant("foresight-required share 0.6 -> 0.5", "learning/outcomes.py", "FORESIGHT_KEPT = 0.6",
           "FORESIGHT_KEPT = 0.5", (OUTCOMES,)),
    Mutant("R_I6 target: fewer -> more", "learning/outcomes.py", 'p["learned"] < p["reference"] and',
           'p["learned"] > p["reference"] and', (OUTCOMES,)),
    Mutant("foresight-required: oracle's verdict ignored", "learning/outcomes.py",
           "return ~broken(baselines[ORACLE], rule) & broken(baselines[REFERENCE], rule)",
           "return broken(baselines[REFERENCE], rule)", (OUTCOMES,)),
    Mutant("McNemar one-sided", "learning/stats.py", "return min(1.0, 2.0 * binomial_tail(min(b, c), n))",
           "return min(1.0, binomial_tail(min(b, c), n))", (STATS,)),
    Mutant("Wilson z² / (2n) -> z² / n", "learning/stats.py", "centre = (p + z * z / (2 * n))",
           "centre = (p + z * z / n)", (STATS,)),
    Mutant("choose_weight: ties go to the largest weight", "learning/experiment.py",
           "key=lambda w: (*rank(table[w]), w)", "key=lambda w: (*rank(table[w]), -w)", (UNITS,)),
    Mutant("rank: R_I2 before R_G1", "learning/experiment.py",
           "*(counts[r] for r in RULES), counts", "*(counts[r] for r in RULES[::-1]), counts", (UNITS,)),
    Mutant("rank: collisions ignored", "learning/experiment.py",
           'return (counts["ego_at_fault_collisions"], ', "return (", (UNITS,)),
    Mutant("shipped_seed: ties go to the largest seed", "learning/experiment.py",
           '(*rank(runs[s]["selection"][str(float(runs[s]["weight"]))]), s))',
           '(*rank(runs[s]["selection"][str(float(runs[s]["weight"]))]), -s))', (UNITS,)),
    # ---------------------------------------------------------------- rewards and TD (behind replaced change-detectors)
    Mutant("PROGRESS_WEIGHT 8 -> 9", "learning/rewards.py", "PROGRESS_WEIGHT = 8.0", "PROGRESS_WEIGHT = 9.0",
           (REWARDS,)),
    Mutant("ROBUSTNESS_WEIGHT 10 -> 12", "learning/rewards.py", "ROBUSTNESS_WEIGHT = 10.0",
           "ROBUSTNESS_WEIGHT = 12.0", (REWARDS,)),
    Mutant("gamma 0.99 -> 0.98", "learning/args.py", "gamma: float = opt(0.99,", "gamma: float = opt(0.98,", (TD,)),
    Mutant("lam 0.95 -> 0.9", "learning/args.py", "lam: float = opt(0.95,", "lam: float = opt(0.9,", (TD,)),
]


class Interrupted(Exception):
    pass


def _on_signal(signum, frame):  # SIGTERM / SIGHUP: unwind through the finally that restores the file
    raise Interrupted(f"signal {signum}")


class Files:
    """Writes to the files under mutation, each write with a modification second not used before."""

    def __init__(self) -> None:
        self.last: dict[Path, int] = {}

    def write(self, path: Path, text: str) -> None:
        held = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
        signal.pthread_sigmask(signal.SIG_BLOCK, held)  # a Ctrl-C waits until the file is whole
        try:
            path.write_text(text, encoding="utf-8")
            stamp = max(int(time.time()), self.last.get(path, 0) + 1, int(path.stat().st_mtime))
            os.utime(path, (stamp, stamp))
            self.last[path] = stamp
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, held)


def pytest_command(tests, report: Path) -> list[str]:
    return [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", f"--junitxml={report}", *tests]


def test_env() -> dict[str, str]:
    return {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONDONTWRITEBYTECODE": "1"}


def junit(report: Path) -> tuple[str, str]:
    """('3 run, 1 failed', the first failing test) from pytest's JUnit XML report."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(report).getroot()
    except (OSError, ET.ParseError):
        return "", ""
    cases = root.findall(".//testcase")
    bad = [c for c in cases if c.find("failure") is not None or c.find("error") is not None]
    skipped = sum(c.find("skipped") is not None for c in cases)
    tally = f"{len(cases) - skipped} run" + (f", {len(bad)} failed" if bad else "")
    return tally, bad[0].get("name", "") if bad else ""


def run_tests(tests, timeout: float) -> tuple[str, str, str, float]:
    """(outcome, counts, first failing test, seconds) of pytest on `tests`; the outcome is 'failed',
    'passed', 'timeout' or 'error (rc N)' (no test failed, but pytest did not pass either)."""
    import tempfile

    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "junit.xml"
        try:
            proc = subprocess.run(pytest_command(tests, report), cwd=ROOT, env=test_env(), capture_output=True,
                                  text=True, timeout=timeout, check=False)
        except subprocess.TimeoutExpired:
            return "timeout", "", "", time.perf_counter() - start
        seconds = time.perf_counter() - start
        tally, first = junit(report)
    outcome = {0: "passed", 1: "failed"}.get(proc.returncode, f"error (rc {proc.returncode})")
    if outcome == "failed" and not first:  # rc 1 without a failing test: not a kill by a test
        outcome = "error (rc 1)"
    return outcome, tally, first, seconds


def mutate_and_test(m: Mutant, files: Files, timeout: float) -> dict:
    path = ROOT / m.file
    original = path.read_text(encoding="utf-8")  # afresh: others may have changed it since the last mutant
    n = original.count(m.original)
    if n != 1:
        return {"result": f"not run: original text found {n} times", "counts": "", "by": "", "seconds": 0.0}
    mutated = original.replace(m.original, m.replacement, 1)
    try:
        files.write(path, mutated)
        outcome, tally, first, seconds = run_tests(m.tests, timeout)
    finally:
        restore(path, original, mutated, m, files)
    result = {"failed": "killed", "passed": "SURVIVED", "timeout": "killed (timeout)"}.get(outcome, outcome)
    return {"result": result, "counts": tally, "by": first, "seconds": seconds}


def restore(path: Path, original: str, mutated: str, m: Mutant, files: Files) -> None:
    now = path.read_text(encoding="utf-8")
    if now == mutated:
        files.write(path, original)
    elif now.count(m.replacement) == 1 and m.replacement:
        # Someone edited the file meanwhile: take out only the mutant, keep their edit.
        print(f"warning: {m.file} changed during the run; reverting only the mutant", file=sys.stderr)
        files.write(path, now.replace(m.replacement, m.original, 1))
    else:
        print(f"warning: {m.file} changed during the run; writing back the text from before the mutant",
              file=sys.stderr)
        files.write(path, original)


def table(rows: list[tuple[Mutant, dict]]) -> str:
    lines = ["| mutant | file | tests run | result | killed by | seconds |", "|---|---|---|---|---|---|"]
    for m, r in rows:
        tests = ", ".join(Path(t.split("::")[0]).name + ("::" + t.split("::", 1)[1] if "::" in t else "")
                          for t in m.tests)
        ran = f"{tests} ({r['counts']})" if r["counts"] else tests
        by = (r["by"] or "–").replace("|", r"\|")
        lines.append(f"| {m.name} | {m.file} | {ran} | {r['result']} | {by} | {r['seconds']:.1f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-k", action="append", default=[], help="only mutants whose name contains this (repeatable)")
    parser.add_argument("--list", action="store_true", help="list the mutants and exit")
    parser.add_argument("--timeout", type=float, default=180.0, help="seconds per test run (default 180)")
    parser.add_argument("--no-baseline", action="store_true", help="skip running the tests on the unmutated code")
    parser.add_argument("--markdown", type=Path, help="also write the table to this file")
    args = parser.parse_args(argv)

    chosen = [m for m in MUTANTS if not args.k or any(k.lower() in m.name.lower() for k in args.k)]
    if args.list:
        for m in chosen:
            print(f"{m.name}\n    {m.file}: {m.original!r} -> {m.replacement!r}\n    tests: {' '.join(m.tests)}")
        return 0
    problems = []
    for m in chosen:
        path = ROOT / m.file
        n = path.read_text(encoding="utf-8").count(m.original) if path.exists() else -1
        if n != 1:
            problems.append(f"{m.name}: {m.file}: " + ("no such file" if n < 0 else f"original text found {n} times"))
    if problems:
        print("refusing to start; these mutants do not match the files as they are:\n  " + "\n  ".join(problems),
              file=sys.stderr)
        return 2

    if not args.no_baseline:
        tests = sorted({t for m in chosen for t in m.tests})
        outcome, tally, _, seconds = run_tests(tests, args.timeout * 2)
        print(f"baseline: {' '.join(tests)}: {outcome} ({tally}, {seconds:.1f} s)", flush=True)
        if outcome != "passed":
            print("the tests fail on the unmutated code: a kill would mean nothing", file=sys.stderr)
            return 2

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _on_signal)
    files = Files()
    rows = []
    start = time.perf_counter()
    try:
        for k, m in enumerate(chosen, start=1):
            r = mutate_and_test(m, files, args.timeout)
            rows.append((m, r))
            by = f", by {r['by']}" if r["by"] else ""
            print(f"[{k}/{len(chosen)}] {m.name}: {r['result']} ({r['counts']}{by}, {r['seconds']:.1f} s)", flush=True)
    except (KeyboardInterrupt, Interrupted) as err:
        print(f"interrupted ({str(err) or 'Ctrl-C'}); every file is back as it was", file=sys.stderr)
    text = table(rows)
    killed = sum(r["result"].startswith("killed") for _, r in rows)
    survived = [m.name for m, r in rows if r["result"] == "SURVIVED"]
    text += (f"\n\n{killed} of {len(rows)} killed in {time.perf_counter() - start:.0f} s"
             + (f"; survived: {', '.join(survived)}" if survived else "") + "\n")
    print("\n" + text)
    if args.markdown:
        args.markdown.write_text(text, encoding="utf-8")
    return 1 if survived or len(rows) < len(chosen) else 0


if __name__ == "__main__":
    sys.exit(main())
