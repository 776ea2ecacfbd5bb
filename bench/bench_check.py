"""Checking a full-size recording: every vehicle as ego against R_G1, R_I2 and R_I6.

    python bench/bench_check.py [--duration 1020] [--density 12] [--egos N]

Generates a seeded highD-like recording (3 lanes per direction), then times `stlkit.check` over
all its vehicles and prints seconds, vehicle-frames per second and the peak resident memory.
Then it times one safe-distance rule written twice, with the built-in predicate and with the
per-vehicle arithmetic of the rule language, on the same recording, and prints their ratio.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

from stlkit.traffic.generator import GeneratorConfig, generate_recording
from stlkit.traffic.monitor import check
from stlkit.traffic.rulefiles import load_rules

#: The safe distance of R_G1, once as the built-in predicate and once as arithmetic of signals.
SAFE_DISTANCE = """
rule BUILTIN "safe distance, built-in predicate" (bench):
    G(forall x: in_same_lane(ego, x) & in_front_of(ego, x) -> keeps_safe_distance_prec(ego, x))
rule ARITHMETIC "safe distance, per-vehicle arithmetic" (bench):
    G(forall x: in_same_lane(ego, x) & in_front_of(ego, x)
                -> x.rear - ego.front >= ego.vx * ego.vx / 21 m/s^2 - x.vx * x.vx / 21 m/s^2 + 0.4 s * ego.vx)
"""


def time_rule(scenarios, rules, rule: str, egos: int | None) -> float:
    start = time.perf_counter()
    for sc in scenarios:
        check(sc, rules, ego=list(sc.traffic.ids[:egos]) if egos else None, rule_names=[rule])
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=1020.0, help="[s] recording length")
    parser.add_argument("--density", type=float, default=12.0, help="[veh/km/lane]")
    parser.add_argument("--egos", type=int, default=None, help="check only the first N vehicles per direction")
    args = parser.parse_args()
    print(f"# {platform.machine()}, {os.cpu_count()} cores")
    scenarios = generate_recording(GeneratorConfig(duration=args.duration, lanes=3, density=args.density), 1)
    rules = load_rules()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    vehicles = frames = 0
    start = time.perf_counter()
    for sc in scenarios:
        ids = list(sc.traffic.ids[: args.egos]) if args.egos else None
        verdicts = check(sc, rules, ego=ids)
        egos = {v.ego for v in verdicts}
        vehicles += len(egos)
        frames += sum(len(v.trace) for v in verdicts if v.rule == "R_G1")
    elapsed = time.perf_counter() - start
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{vehicles} vehicles, {frames} vehicle-frames, 3 rules: {elapsed:.1f} s "
          f"({elapsed / vehicles * 1e3:.1f} ms per vehicle, {frames / elapsed:.3g} vehicle-frames/s); "
          f"peak RSS {rss:.0f} MiB ({rss0:.0f} MiB before checking)")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "safe.stl"
        path.write_text(SAFE_DISTANCE)
        own = load_rules(path)
    seconds = {rule: min(time_rule(scenarios, own, rule, args.egos) for _ in range(2)) for rule in ("BUILTIN", "ARITHMETIC")}
    print(f"safe distance over {vehicles} vehicles: built-in predicate {seconds['BUILTIN']:.2f} s, per-vehicle "
          f"arithmetic {seconds['ARITHMETIC']:.2f} s (ratio {seconds['ARITHMETIC'] / seconds['BUILTIN']:.2f})")


if __name__ == "__main__":
    main()
