"""Large temporary arrays from the heap: glibc's allocator set for an array evaluator.

The evaluator makes and drops many temporary arrays of the same few sizes (a batch of
candidates × vehicles × samples is about 2 MB). glibc maps an array above its mmap threshold
afresh and unmaps it when freed, and returns the free top of its heap above the trim
threshold; the memory then has to be faulted in again for the next array, and that costs more
than the arithmetic: R_G1 on 375 candidates × 30 vehicles × 20 samples took 47 ms with glibc's
adaptive defaults and 18 ms with these values (`bench/bench_cycle.py`). Dask's nanny also turns
the adaptive threshold off (MALLOC_TRIM_THRESHOLD_), so that every such array is mapped.

With these values arrays up to 32 MiB come from the heap and up to 64 MiB of freed heap stays
with the process: at most 64 MiB more resident memory for many times fewer page faults. Other C
libraries are left alone.
"""

from __future__ import annotations

import ctypes
import functools

__all__ = ["keep_large_arrays_on_heap", "release_free_memory", "MMAP_THRESHOLD", "TRIM_THRESHOLD"]

#: [bytes] blocks up to this size come from the heap, not from a mapping of their own
MMAP_THRESHOLD = 32 << 20
#: [bytes] freed memory at the top of the heap up to this size is kept for the next arrays
TRIM_THRESHOLD = 64 << 20
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameter numbers


@functools.cache
def keep_large_arrays_on_heap() -> bool:
    """Set glibc's thresholds in this process, once; False where the C library is not glibc."""
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))


def release_free_memory() -> bool:
    """Give the heap's free memory back to the system (glibc's malloc_trim); False where the C
    library is not glibc.

    After a large file is read, much of the heap is free but lies between arrays still in use, and
    glibc returns only the free top of the heap by itself: reading a 17-minute highD recording left
    about 150 MiB free but resident, on top of the 170 MiB of arrays read.
    """
    try:
        return bool(ctypes.CDLL("libc.so.6").malloc_trim(0))
    except (OSError, AttributeError):
        return False
