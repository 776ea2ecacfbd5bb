"""Load time and peak memory of `read_recording` for a full-size highD recording.

A recording like highD's: 17 min at 25 Hz (22 500 frames), 3 lanes per direction, about 1 000
vehicles crossing a 420 m section on straight lines. It is written once with `write_recording`,
then read in a fresh process, so that the peak resident memory is that of the read alone.

    python bench/bench_io.py [--vehicles 1000] [--frames 22500]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from stlkit.traffic.highd import read_recording, write_recording
from stlkit.traffic.world import Road, Scenario, Traffic

LANE = 3.75  # [m]
DT = 0.04  # [s]


def synthetic(direction: int, n: int, frames: int, first_id: int, rng: np.random.Generator) -> Scenario:
    """`n` vehicles that cross the section at constant speed, built row-wise (no dense arrays)."""
    road = Road((0.0, LANE, 2 * LANE, 3 * LANE), 0.0, 420.0, speed_limit=None)
    truck = rng.random(n) < 0.2
    v = np.where(truck, rng.uniform(22, 25, n), rng.uniform(28, 40, n))  # (n,) [m/s]
    lane = np.where(truck, 0, rng.integers(0, 3, n))
    count = np.minimum(np.ceil(420.0 / (v * DT)).astype(np.int64), frames)  # (n,) samples on the section
    start = rng.integers(0, frames - count + 1)
    offsets = np.r_[0, np.cumsum(count)]
    k = np.repeat(np.arange(n), count)  # (R,) vehicle of each row
    t = (np.arange(offsets[-1]) - offsets[k]) * DT  # (R,) [s] since entering
    vx = v[k]
    traffic = Traffic(dt=DT, ids=np.arange(first_id, first_id + n), start=start, offsets=offsets,
                      x=vx * t, y=road.centres[lane][k], vx=vx, vy=np.zeros_like(t), ax=np.zeros_like(t),
                      ay=np.zeros_like(t), heading=np.zeros_like(t),
                      length=np.where(truck, rng.uniform(12, 18, n), rng.uniform(4, 5, n)),
                      width=np.where(truck, 2.5, rng.uniform(1.7, 2.0, n)),
                      vehicle_class=np.where(truck, "Truck", "Car").astype(object))
    return Scenario(road, traffic, {"direction": direction})


def peak_rss() -> float:
    """This process's peak resident memory [MiB] (VmHWM; ru_maxrss would count the parent's peak too)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def measure_read(path: str) -> None:
    """Read the recording in this (fresh) process and print time and peak memory."""
    base = peak_rss()
    tracemalloc.start()
    t0 = time.perf_counter()
    scenarios = read_recording(path)
    elapsed = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    rss = peak_rss()
    rows = sum(len(s.traffic.x) for s in scenarios)
    print(f"read_recording: {elapsed:.2f} s for {rows} rows ({rows / elapsed / 1e6:.2f} M rows/s)")
    print(f"peak traced memory {peak / 2**20:.0f} MiB; peak RSS {rss:.0f} MiB ({rss - base:.0f} MiB above the "
          f"{base:.0f} MiB after imports)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=1000)
    parser.add_argument("--frames", type=int, default=22500)
    parser.add_argument("--read", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.read:
        return measure_read(args.read)
    rng = np.random.default_rng(0)
    half = args.vehicles // 2
    scenarios = [synthetic(1, half, args.frames, 1, rng),
                 synthetic(2, args.vehicles - half, args.frames, half + 1, rng)]
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "01_tracks.csv"
        t0 = time.perf_counter()
        write_recording(scenarios, path)
        size = sum(f.stat().st_size for f in Path(folder).iterdir()) / 2**20
        print(f"{args.vehicles} vehicles, {args.frames} frames; write_recording: {time.perf_counter() - t0:.2f} s, "
              f"{size:.0f} MiB of files")
        subprocess.run([sys.executable, __file__, "--read", str(path)], check=True)


if __name__ == "__main__":
    main()
