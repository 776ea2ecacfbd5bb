"""Checking a full-size recording: every vehicle as ego against R_G1, R_I2 and R_I6.

    python bench/bench_check.py [--duration 1020] [--density 12] [--egos N]

Generates a seeded highD-like recording (3 lanes per direction), then times `stlkit.check` over
all its vehicles and prints seconds, vehicle-frames per second and the peak resident memory.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time

from stlkit.generator import GeneratorConfig, generate_recording
from stlkit.monitor import check
from stlkit.program import load_rules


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


if __name__ == "__main__":
    main()
