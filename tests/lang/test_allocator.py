"""The allocator settings of the evaluator and the views it reads vehicles through."""

import ctypes
import platform

import numpy as np
import pytest

from stlkit.lang import allocator
from stlkit.lang.registry import Trace, place


def test_the_thresholds_are_those_documented():
    assert allocator.MMAP_THRESHOLD == 32 * 2**20 and allocator.TRIM_THRESHOLD == 64 * 2**20


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_glibc_takes_the_thresholds():
    assert allocator.keep_large_arrays_on_heap() is True
    ctypes.CDLL("libc.so.6")  # still loadable: nothing was replaced


def test_a_view_is_made_once_per_variable_and_depth_and_reads_the_trace():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3, 5))
    trace = Trace({"x": rng.normal(size=5)}, {"x": x})
    view = trace.view(1, 2)
    assert trace.view(1, 2) is view and trace.view(2, 2) is not view and trace.view(1, 1) is not view
    np.testing.assert_array_equal(view.x, place(x, 1, 2))
    assert view.x is view["x"]  # read once
    np.testing.assert_array_equal(trace.view(2, 2).x, place(x, 2, 2))
    assert Trace({"x": np.zeros(5)}).view(None, 0) is not trace.view(None, 0)  # one set per trace
