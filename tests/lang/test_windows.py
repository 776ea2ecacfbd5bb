"""The O(T) window algorithms against the definitions, sample by sample."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from stlkit.lang import windows as w

arrays = st.integers(1, 3).flatmap(lambda rows: st.integers(1, 40).flatmap(
    lambda T: st.lists(st.integers(-5, 5), min_size=rows * T, max_size=rows * T).map(
        lambda v: np.array(v, float).reshape(rows, T))))
bounds = st.tuples(st.integers(0, 12), st.one_of(st.none(), st.integers(0, 45)))


def window(T, t, lo, hi):
    end = T - 1 if hi is None else min(T - 1, t + lo + hi)
    return range(t + lo, end + 1)


@given(arrays, bounds)
def test_future_min_and_max(a, b):
    lo, width = b
    hi = None if width is None else lo + width
    T = a.shape[-1]
    want_min = [[min([row[u] for u in window(T, t, lo, width)] or [np.inf]) for t in range(T)] for row in a]
    want_max = [[max([row[u] for u in window(T, t, lo, width)] or [-np.inf]) for t in range(T)] for row in a]
    np.testing.assert_array_equal(w.future_min(a, lo, hi), want_min)
    np.testing.assert_array_equal(w.future_max(a, lo, hi), want_max)


@given(arrays, arrays, bounds)
def test_until(phi, psi, b):
    lo, width = b
    hi = None if width is None else lo + width
    T = min(phi.shape[-1], psi.shape[-1])
    phi, psi = phi[:1, :T], psi[:1, :T]

    def at(t):
        return max([min([psi[0, u]] + [phi[0, v] for v in range(t, u)]) for u in window(T, t, lo, width)]
                   or [-np.inf])

    np.testing.assert_array_equal(w.until(phi, psi, lo, hi)[0], [at(t) for t in range(T)])


@given(arrays, arrays, bounds)
def test_since_is_until_backwards(phi, psi, b):
    lo, width = b
    hi = None if width is None else lo + width
    T = min(phi.shape[-1], psi.shape[-1])
    phi, psi = phi[:1, :T], psi[:1, :T]

    def at(t):
        start = 0 if width is None else max(0, t - lo - width)
        cands = range(start, t - lo + 1) if t - lo >= 0 else range(0)
        return max([min([psi[0, u]] + [phi[0, v] for v in range(u + 1, t + 1)]) for u in cands] or [-np.inf])

    np.testing.assert_array_equal(w.since(phi, psi, lo, hi)[0], [at(t) for t in range(T)])


@given(st.lists(st.booleans(), min_size=1, max_size=30).map(np.array), bounds)
def test_window_count(valid, b):
    lo, width = b
    hi = None if width is None else lo + width
    T = len(valid)
    np.testing.assert_array_equal(w.window_count(valid, lo, hi),
                                  [sum(valid[u] for u in window(T, t, lo, width)) for t in range(T)])
