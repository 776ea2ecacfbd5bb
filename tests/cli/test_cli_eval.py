"""`stlkit eval`: the time axis comes from a `t` or `time` column of the CSV, or from --dt."""

import numpy as np
import pandas as pd
import pytest

from stlkit.cli import main

A = [3.0, 1.0, 4.0, -1.0, 5.0, 9.0]
#: G[0, 0.2](a > 0) at dt = 0.1: the minimum of a over this sample and the next two (fewer at the end).
RHO = [1.0, -1.0, -1.0, -1.0, 5.0, 9.0]


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def write(path, text):
    path.write_text(text)
    return path


def fails(capsys, *argv):
    """The one-line error of a failing eval (exit 2, nothing on stdout, no traceback)."""
    code, out, err = run(capsys, "eval", *argv)
    assert code == 2, (out, err)
    assert out == ""
    assert "Traceback" not in err
    return err.strip()


@pytest.mark.parametrize("column", ["t", "time"])
def test_the_time_column_gives_dt_and_the_output_times(capsys, tmp_path, column):
    times = 5.0 + 0.1 * np.arange(len(A))
    csv = tmp_path / "s.csv"
    pd.DataFrame({column: times, "a": A}).to_csv(csv, index=False)
    rho_csv = tmp_path / "rho.csv"
    code, out, err = run(capsys, "eval", "G[0, 0.2](a > 0)", csv, "--out", rho_csv)
    assert code == 0, err
    got = pd.read_csv(rho_csv)
    assert list(got.columns) == ["t", "robustness"]
    np.testing.assert_allclose(got["robustness"], RHO)
    np.testing.assert_allclose(got["t"], times)


def test_the_time_column_is_not_a_signal(capsys, tmp_path):
    csv = write(tmp_path / "s.csv", "t,a\n0,1\n0.1,2\n")
    err = fails(capsys, "G(t > 0)", csv)
    assert "unknown signal 't'" in err


def test_printed_table_shows_the_input_times(capsys, tmp_path):
    csv = write(tmp_path / "s.csv", "time,a\n2.0,1\n2.5,-2\n3.0,3\n")
    code, out, err = run(capsys, "eval", "a > 0", csv)
    assert code == 0, err
    rows = [line.split() for line in out.strip().splitlines()]
    assert rows[0] == ["t", "robustness"]
    assert [(float(t), float(r)) for t, r in rows[1:]] == [(2.0, 1.0), (2.5, -2.0), (3.0, 3.0)]


def test_a_window_in_seconds_follows_the_time_columns_step(capsys, tmp_path):
    # step 0.5 s: G[0, 1] spans this sample and the next two
    csv = tmp_path / "s.csv"
    pd.DataFrame({"t": 0.5 * np.arange(len(A)), "a": A}).to_csv(csv, index=False)
    rho_csv = tmp_path / "rho.csv"
    code, out, err = run(capsys, "eval", "G[0, 1](a > 0)", csv, "--out", rho_csv)
    assert code == 0, err
    np.testing.assert_allclose(pd.read_csv(rho_csv)["robustness"], RHO)


def test_an_uneven_time_column_is_an_error_naming_the_row(capsys, tmp_path):
    csv = write(tmp_path / "s.csv", "t,a\n0.0,1\n0.1,1\n0.2,1\n0.3,1\n0.4,1\n0.6,1\n0.7,1\n")
    assert fails(capsys, "a > 0", csv) == (
        f"stlkit eval: error: {csv}: row 7: column 't': the time steps by 0.2 s here but by 0.1 s before; "
        "the time axis must be evenly spaced")


def test_an_uneven_first_step_is_reported_against_the_steps_after(capsys, tmp_path):
    csv = write(tmp_path / "s.csv", "time,a\n0.0,1\n0.5,1\n0.6,1\n0.7,1\n")
    assert fails(capsys, "a > 0", csv) == (
        f"stlkit eval: error: {csv}: row 3: column 'time': the time steps by 0.5 s here but by 0.1 s after; "
        "the time axis must be evenly spaced")


def test_jitter_within_the_tolerance_is_accepted(capsys, tmp_path):
    csv = write(tmp_path / "s.csv", "t,a\n0.0,1\n0.10000001,2\n0.2,3\n")
    code, out, err = run(capsys, "eval", "a > 0", csv)
    assert code == 0, err


@pytest.mark.parametrize("times, message", [
    ("0.0 0.1 0.2 0.2 0.3", "row 5: column 't': the time goes from 0.2 s to 0.2 s; "
                            "the time axis must be strictly increasing"),
    ("0.0 0.1 0.2 0.1 0.3", "row 5: column 't': the time goes from 0.2 s to 0.1 s; "
                            "the time axis must be strictly increasing"),
])
def test_a_time_column_that_does_not_increase_is_an_error(capsys, tmp_path, times, message):
    csv = write(tmp_path / "s.csv", "t,a\n" + "".join(f"{t},1\n" for t in times.split()))
    assert fails(capsys, "a > 0", csv) == f"stlkit eval: error: {csv}: {message}"


def test_a_non_numeric_time_keeps_the_located_error(capsys, tmp_path):
    csv = write(tmp_path / "s.csv", "t,a\n0.0,1\nsoon,1\n")
    assert fails(capsys, "a > 0", csv) == (
        f"stlkit eval: error: {csv}: row 3: column 't': expected a number, got 'soon'")


def test_a_missing_time_is_an_error(capsys, tmp_path):
    csv = write(tmp_path / "s.csv", "t,a\n0.0,1\n,1\n0.2,1\n")
    assert fails(capsys, "a > 0", csv) == (
        f"stlkit eval: error: {csv}: row 3: column 't': expected a time in seconds, got an empty cell")


def test_both_t_and_time_is_an_error(capsys, tmp_path):
    csv = write(tmp_path / "s.csv", "t,time,a\n0,0,1\n0.1,0.1,1\n")
    assert fails(capsys, "a > 0", csv) == (
        f"stlkit eval: error: {csv}: the CSV has both a 't' and a 'time' column; "
        "keep one of them as the time axis [s]")


def test_dt_that_disagrees_with_the_time_column_is_an_error(capsys, tmp_path):
    csv = write(tmp_path / "s.csv", "t,a\n0.0,1\n0.1,1\n0.2,1\n")
    assert fails(capsys, "a > 0", csv, "--dt", "0.2") == (
        f"stlkit eval: error: {csv}: --dt 0.2 disagrees with the time column 't', which steps by 0.1 s; "
        "leave --dt out, it is only for a CSV without a time column")


def test_dt_that_agrees_with_the_time_column_is_accepted(capsys, tmp_path):
    csv = tmp_path / "s.csv"
    pd.DataFrame({"t": 0.1 * np.arange(len(A)), "a": A}).to_csv(csv, index=False)
    rho_csv = tmp_path / "rho.csv"
    code, out, err = run(capsys, "eval", "G[0, 0.2](a > 0)", csv, "--dt", "0.1", "--out", rho_csv)
    assert code == 0, err
    np.testing.assert_allclose(pd.read_csv(rho_csv)["robustness"], RHO)


def test_neither_a_time_column_nor_dt_is_an_error(capsys, tmp_path):
    csv = write(tmp_path / "s.csv", "a\n1\n2\n")
    assert fails(capsys, "a > 0", csv) == (
        f"stlkit eval: error: {csv}: the CSV has no time column: "
        "add a 't' column of sample times [s] or pass --dt")


def test_a_single_sample_with_a_time_column_needs_dt(capsys, tmp_path):
    csv = write(tmp_path / "s.csv", "t,a\n4.0,2\n")
    assert fails(capsys, "a > 0", csv) == (
        f"stlkit eval: error: {csv}: the CSV has a single sample, so its time column 't' gives no step; "
        "pass --dt")
    code, out, err = run(capsys, "eval", "G[0, 0.2](a > 0)", csv, "--dt", "0.1")
    assert code == 0, err
    assert [float(x) for x in out.split()[2:]] == [4.0, 2.0]


def test_dt_still_works_without_a_time_column(capsys, tmp_path):
    csv = tmp_path / "s.csv"
    pd.DataFrame({"a": A}).to_csv(csv, index=False)
    rho_csv = tmp_path / "rho.csv"
    code, out, err = run(capsys, "eval", "G[0, 0.2](a > 0)", csv, "--dt", "0.1", "--out", rho_csv)
    assert code == 0, err
    got = pd.read_csv(rho_csv)
    np.testing.assert_allclose(got["robustness"], RHO)
    np.testing.assert_allclose(got["t"], 0.1 * np.arange(len(A)))


def test_help_says_dt_is_for_a_csv_without_a_time_column(capsys):
    with pytest.raises(SystemExit):
        main(["eval", "--help"])
    assert "without a 't' or 'time' column" in " ".join(capsys.readouterr().out.split())
