"""Generator time per simulated minute, and for a full 17-minute 3-lane recording.

Each recording simulates both driving directions, each with 60 s of warm-up before it is
recorded, so short recordings pay that fixed cost; the per-minute figure is the slope between a
2-minute and a full recording, the full time includes everything. Writing the highD files is
timed separately.

    python bench/bench_generator.py [--lanes 3] [--density 12] [--duration 1020]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from stlkit.traffic.generator import GeneratorConfig, generate_recording
from stlkit.traffic.highd import write_recording


def timed(config: GeneratorConfig):
    t0 = time.perf_counter()
    scenarios = generate_recording(config)
    return time.perf_counter() - t0, scenarios


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--lanes", type=int, default=3)
    p.add_argument("--density", type=float, default=12.0, help="vehicles per km and lane")
    p.add_argument("--duration", type=float, default=1020.0, help="[s] of the full recording")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    base = GeneratorConfig(duration=120.0, lanes=args.lanes, density=args.density, seed=args.seed)
    full = GeneratorConfig(duration=args.duration, lanes=args.lanes, density=args.density, seed=args.seed)

    short_s, _ = timed(base)
    full_s, scenarios = timed(full)
    per_minute = (full_s - short_s) / ((full.duration - base.duration) / 60.0)
    vehicles = sum(s.traffic.num_vehicles for s in scenarios)
    rows = sum(len(s.traffic.x) for s in scenarios)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_recording(scenarios, Path(tmp) / "01_tracks.csv")
        write_s = time.perf_counter() - t0

    print(f"generator, {args.lanes} lanes, {args.density:g} veh/km/lane, both directions")
    print(f"  {base.duration / 60:.0f}-minute recording:   {short_s:7.2f} s")
    print(f"  {full.duration / 60:.0f}-minute recording:  {full_s:7.2f} s  ({vehicles} vehicles, {rows} rows at 25 Hz)")
    print(f"  per simulated minute:  {per_minute:7.3f} s")
    print(f"  writing the highD files: {write_s:5.2f} s")


if __name__ == "__main__":
    main()
