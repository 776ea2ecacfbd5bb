"""`stlkit check --scheduler ADDRESS`: the recordings of a check on a Dask cluster.

The work items are those of `--jobs` (`batch.work_items`): each recording whole, or, with fewer
recordings than the cluster has worker threads, each split into blocks of every n-th ego. Every
item is one task; its result is the same dict `check_file` returns in a local worker, so the
report is merged exactly as on one machine. The workers read the files themselves: they need
stlkit installed and the files at the same paths (a shared file system).

Dask's nanny starts each worker with MALLOC_TRIM_THRESHOLD_=65536, which also turns off glibc's
adaptive mmap threshold: every large temporary array of the evaluator is then mapped and unmapped
afresh, and a check ran 3.7 times slower in a worker than in a plain process (36 s against 9.0 s
for a 120 s recording). Each task therefore sets the evaluator's thresholds in its worker first
(`stlkit.lang.allocator`).
"""

from __future__ import annotations

from stlkit.errors import UsageError
from stlkit.lang.allocator import keep_large_arrays_on_heap
from stlkit.traffic.batch import check_file, work_items

__all__ = ["check_on_cluster", "check_task"]

CONNECT_TIMEOUT = 10.0  # [s] to reach the scheduler


def check_on_cluster(address: str, files: list[str], options: dict) -> list[dict]:
    """The pieces of the report, in the order of the work items, computed on the cluster at `address`."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise UsageError("--scheduler needs dask.distributed, which is not installed: "
                         "pip install 'stlkit[dask]'") from None
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as err:
        raise UsageError(f"--scheduler {address}: cannot reach a Dask scheduler there ({err})") from None
    with client:
        threads = sum(client.nthreads().values())
        items = work_items(files, max(threads, 1))
        futures = client.map(check_task, [f for f, _ in items], [options] * len(items), [p for _, p in items],
                             pure=False)
        return client.gather(futures)  # a task's StlError is raised here, as on one machine


def check_task(path: str, options: dict, part: tuple[int, int]) -> dict:
    """`check_file` as a task on a worker, with the worker's memory allocator made fit for it."""
    keep_large_arrays_on_heap()
    return check_file(path, options, part)
