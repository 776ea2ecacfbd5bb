"""Throughput of the compiled robustness evaluator: samples per second, and peak memory per sample.

    python bench/bench_stl.py [--quick]

Prints one line per formula and trace length; figures go into docs/performance.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import tracemalloc

import numpy as np

from stlkit.lang.compile import compile_formula

FORMULAS = ["G[0, 2](x > 0)", "H[0, 1](x > 0)", "a > 0 U[0, 1] b > 0", "G(a > 0 -> b > 0)"]
DT = 0.04


def best_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def peak_bytes(fn) -> int:
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="fewer sizes and repeats")
    args = parser.parse_args()
    sizes = [1_000, 100_000] if args.quick else [1_000, 10_000, 100_000, 1_000_000]
    rng = np.random.default_rng(0)
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}")
    print(f"{'formula':<22} {'shape':>14} {'samples/s':>11} {'peak B/sample':>14}")
    for text in FORMULAS:
        ev = compile_formula(text, DT)
        shapes = [(T,) for T in sizes] + [(1000, 1000)]
        for shape in shapes:
            trace = {"x": rng.normal(size=shape), "a": rng.normal(size=shape), "b": rng.normal(size=shape)}
            n = int(np.prod(shape))
            repeat = max(3, min(50, 2_000_000 // n))
            t = best_time(lambda: ev(trace), repeat)
            peak = peak_bytes(lambda: ev(trace))
            label = "x".join(str(d) for d in shape)
            print(f"{text:<22} {label:>14} {n / t:>11.3g} {peak / n:>14.1f}")


if __name__ == "__main__":
    main()
