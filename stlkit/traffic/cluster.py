"""`stlkit check --scheduler ADDRESS`: the recordings of a check on a Dask cluster.

The work items are those of `--jobs` (`batch.work_items`): each recording whole, or, with fewer
recordings than the cluster has worker threads, each split into blocks of every n-th ego. Every
item is one task; its result is the same dict `check_file` returns in a local worker, so the
report is merged exactly as on one machine. The workers read the files themselves: they need
stlkit installed and the files at the same paths (a shared file system).
"""

from __future__ import annotations

from stlkit.errors import UsageError
from stlkit.traffic.batch import check_file, work_items

__all__ = ["check_on_cluster"]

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
        futures = client.map(check_file, [f for f, _ in items], [options] * len(items), [p for _, p in items],
                             pure=False)
        return client.gather(futures)  # a task's StlError is raised here, as on one machine
