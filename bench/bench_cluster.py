"""`stlkit check --scheduler`: the speed-up of a local Dask cluster over one process.

    python bench/bench_cluster.py [--recordings 4] [--duration 120] [--workers 2]

Writes seeded recordings into a temporary folder, then times the same `stlkit check FOLDER`
with `--jobs 1`, with `--jobs WORKERS` and on a Dask LocalCluster of `--workers` single-threaded worker processes
(started before the clock runs), and prints both times, the speed-up, and that the reports agree.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import tempfile
import time
from pathlib import Path

from stlkit.cli import main as stlkit
from stlkit.traffic.generator import GeneratorConfig, generate_recording
from stlkit.traffic.highd import write_recording


def timed(*argv: str) -> tuple[float, dict]:
    out = io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stdout(out):
        stlkit(["check", *argv, "--format", "json", "--quiet"])
    elapsed = time.perf_counter() - start
    doc = json.loads(out.getvalue())
    doc.pop("provenance")
    return elapsed, doc


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--recordings", type=int, default=4)
    parser.add_argument("--duration", type=float, default=120.0, help="[s] per recording")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    from dask.distributed import LocalCluster

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        vehicles = 0
        for n in range(1, args.recordings + 1):
            scenarios = generate_recording(GeneratorConfig(duration=args.duration, seed=n), n)
            vehicles += sum(s.traffic.num_vehicles for s in scenarios)
            write_recording(scenarios, folder / f"{n:02d}_tracks.csv")
        print(f"# {os.cpu_count()} cores; {args.recordings} recordings of {args.duration:g} s, {vehicles} vehicles")
        one, doc_one = timed(str(folder), "--jobs", "1")
        local, doc_local = timed(str(folder), "--jobs", str(args.workers))
        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            dask, doc_dask = timed(str(folder), "--scheduler", cluster.scheduler_address)
        print(f"--jobs 1            {one:7.2f} s")
        print(f"--jobs {args.workers}            {local:7.2f} s   speed-up {one / local:.2f}x   "
              f"reports equal: {doc_one == doc_local}")
        print(f"Dask, {args.workers} workers     {dask:7.2f} s   speed-up {one / dask:.2f}x   "
              f"reports equal: {doc_one == doc_dask}")


if __name__ == "__main__":
    main()
