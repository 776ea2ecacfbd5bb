"""Reading a CSV table a chunk of rows at a time gives the table `pandas.read_csv` reads whole."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlkit.errors import DataError
from stlkit.traffic import tables
from stlkit.traffic.tables import read_table
from tests.examples import examples

COLUMNS = {"frame": "int", "id": "int", "x": "float", "class": "text"}


def _text(rows, ending: str, trailing: str) -> str:
    lines = ["frame,id,x,class"] + [f"{f},{i},{x!r},{c}" for f, i, x, c in rows]
    return ending.join(lines) + trailing


rows_ = st.lists(st.tuples(st.integers(1, 10**6), st.integers(1, 10**15), st.floats(-1e6, 1e6, allow_nan=False),
                           st.sampled_from(["Car", "Truck", "a b"])), min_size=1, max_size=40)


@settings(max_examples=examples(100), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=rows_, chunk=st.integers(1, 9), ending=st.sampled_from(["\n", "\r\n", "\r"]),
       trailing=st.sampled_from(["", "\n", "\n\n"]))
def test_a_table_read_in_chunks_is_the_table_read_whole(tmp_path, monkeypatch, rows, chunk, ending, trailing):
    """Whatever the chunk size, the line endings (a bare carriage return has no line feed to count)
    and the blank lines at the end, the values, their types and the row numbers of errors are those of
    the whole file read at once."""
    path = tmp_path / "t.csv"
    path.write_text(_text(rows, ending, trailing if ending != "\r" else trailing.replace("\n", "\r")), newline="")
    monkeypatch.setattr(tables, "CHUNK", chunk)
    got = read_table(path, COLUMNS, keys=("frame", "id"))
    whole = pd.read_csv(path, dtype={"class": str})
    assert len(got) == len(rows) and list(got.columns) == list(COLUMNS)
    for c in ("frame", "id"):
        assert got[c].dtype == np.int64
        np.testing.assert_array_equal(got[c].to_numpy(), whole[c].to_numpy())
    np.testing.assert_array_equal(got["x"].to_numpy(), whole["x"].to_numpy())
    assert got["class"].tolist() == whole["class"].tolist()


def test_a_bad_cell_after_the_first_chunk_is_located_on_its_line(tmp_path, monkeypatch):
    path = tmp_path / "t.csv"
    path.write_text(_text([(k, 1, 0.5, "Car") for k in range(1, 20)], "\n", "\n").replace("\n7,1,0.5", "\n7,1,oops"))
    monkeypatch.setattr(tables, "CHUNK", 4)
    with pytest.raises(DataError, match=r"row 8 .*column 'x'"):
        read_table(path, COLUMNS, keys=("frame", "id"))
