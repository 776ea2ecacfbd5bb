"""Reading CSV tables with located errors: every bad cell is reported by file, row and column.

Shared by the highD and the plain trajectory readers. Rows are numbered as lines of the file, the
header being row 1; a table is either read whole or not at all.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from stlkit.errors import DataError

__all__ = ["read_table", "require", "vehicle_rows", "row_number"]

_EXACT = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}


def read_table(path: Path, columns: Mapping[str, str], keys: Sequence[str] = (), *,
               extra: bool = False) -> pd.DataFrame:
    """Read a CSV file whose header is exactly `columns` (name -> "int", "float" or "text"), in order.

    Every numeric cell must be a finite number, a whole one in "int" columns, and no cell may be
    empty; otherwise a `DataError` names the row (the line number in the file, the header being
    row 1), the values of the `keys` columns there, and the column. Blank lines at the end are
    ignored. Numeric columns come back as float64 or int64, text columns as strings.

    With `extra`, further columns may follow `columns`: each must hold numbers, or nothing (NaN,
    "not recorded"), and comes back as float64.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError("no such file", file=str(path))
    header = first_line(path)
    if not header.strip():
        raise DataError("the file is empty", file=str(path))
    got = header.split(",")
    if extra:
        columns = {**columns, **{c: "number?" for c in got[len(columns):] if c not in columns}}
    _check_header(path, got, list(columns))
    dtype = {c: (str if kind == "text" else np.float64) for c, kind in columns.items()}
    try:
        df = _read_csv(path, dtype)
    except pd.errors.ParserError as err:
        found = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", str(err))
        raise DataError(f"row {found[2]}: expected {found[1]} fields, found {found[3]}" if found else str(err),
                        file=str(path)) from None
    except ValueError:  # a token that is not a number; find it in the raw text
        raw = pd.read_csv(path, dtype=str, keep_default_na=False, skip_blank_lines=False, encoding="utf-8-sig")
        lines = _record_lines(path)
        if lines is not None:
            raw.attrs["line"] = tuple(lines[: len(raw)].tolist())
        checks = [(c, (pd.to_numeric(raw[c], errors="coerce").isna() & ((raw[c].str.strip() != "") | (kind != "number?"))
                       ).to_numpy(), _token_problem(raw, c, kind))
                  for c, kind in columns.items() if kind != "text"]
        raise require(path, raw, keys, checks, raising=False) or DataError("unreadable numbers", file=str(path))
    filled = df.notna().any(axis=1).to_numpy()
    df = df.iloc[: len(df) - int(np.argmax(filled[::-1])) if filled.any() else 0]
    if df.empty:
        raise DataError("the file has a header but no data rows", file=str(path))
    lines = _record_lines(path)
    if lines is not None:
        df.attrs["line"] = tuple(lines[: len(df)].tolist())  # a tuple: pandas compares attrs
    checks = []
    for c, kind in columns.items():
        a = df[c].to_numpy()
        if kind == "text":
            checks.append((c, df[c].isna().to_numpy(), lambda i: "missing value"))
        elif kind == "number?":
            checks.append((c, np.isinf(a), _raw_problem(path, c, kind)))
        else:
            bad = ~np.isfinite(a) | ((a != np.round(a)) if kind == "int" else False)
            checks.append((c, bad, _raw_problem(path, c, kind)))
    require(path, df, keys, checks)
    del checks
    for c, kind in columns.items():
        if kind == "int":  # one column at a time, so that the table is not held twice
            a = df[c].to_numpy()
            large = np.flatnonzero(np.abs(a) >= 2.0 ** 53)
            ints = a.astype(np.int64)
            if len(large):  # a float64 holds whole numbers exactly only up to 2^53: read larger ones again
                ints = _exact_ints(path, df, keys, c, large, ints)
            del a
            df[c] = ints
    return df


#: Rows parsed at a time: the parser's buffers stay small next to the table.
CHUNK = 1 << 16


def _read_csv(path: Path, dtype: Mapping[str, type]) -> pd.DataFrame:
    """The whole file as `pd.read_csv` reads it, parsed CHUNK rows at a time into columns allocated
    once for the file's number of lines, so that a large file is held about once: parsed whole, its
    tokens lie beside the table, and joining chunks would copy the table again."""
    size = _lines(path)  # at least the number of data rows, unless lines end in a bare carriage return
    numbers = {c: np.empty(size, dtype=t) for c, t in dtype.items() if t is not str}
    texts: dict[str, list[pd.Series]] = {c: [] for c, t in dtype.items() if t is str}
    n = 0
    with pd.read_csv(path, dtype=dtype, skip_blank_lines=False, encoding="utf-8-sig", chunksize=CHUNK,
                     **_EXACT) as chunks:
        for chunk in chunks:  # a loop over chunks of rows
            m = len(chunk)
            if n + m > size:  # more rows than lines counted: grow
                size = 2 * (n + m)
                numbers = {c: np.concatenate([a[:n], np.empty(size - n, dtype=a.dtype)]) for c, a in numbers.items()}
            for c in chunk.columns:
                if c in texts:
                    texts[c].append(chunk[c])
                else:
                    numbers[c][n:n + m] = chunk[c].to_numpy()
            n += m
    columns = {c: numbers[c][:n] if c in numbers else
               (pd.concat(texts[c], ignore_index=True) if texts[c] else pd.Series([], dtype=str)) for c in dtype}
    return pd.DataFrame(columns, copy=False)


def _lines(path: Path) -> int:
    """The number of lines after the header (a last one without a line break counted)."""
    count, last = 0, b"\n"
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):  # a loop over blocks of the file
            count += block.count(b"\n")
            last = block[-1:]
    return max(count - 1 + (last != b"\n"), 0)


def _exact_ints(path: Path, df: pd.DataFrame, keys: Sequence[str], column: str, rows: np.ndarray,
                values: np.ndarray) -> np.ndarray:
    """`values` with the given rows read again from the file's text, exactly, as int64."""
    tokens = pd.read_csv(path, usecols=[column], dtype=str, keep_default_na=False, skip_blank_lines=False,
                         encoding="utf-8-sig")[column].to_numpy()
    values = values.copy()
    bad = np.zeros(len(df), dtype=bool)
    problems: dict[int, str] = {}
    for i in rows:  # only the rows beyond 2^53, on the way to an error or to exact values
        token = str(tokens[i]).strip()
        if not re.fullmatch(r"[+-]?\d+", token):
            bad[i], problems[i] = True, f"expected a whole number written in digits, got {token!r}"
        elif not -2**63 <= int(token) < 2**63:
            bad[i], problems[i] = True, f"{token} lies outside the 64-bit range of whole numbers (±9.2e18)"
        else:
            values[i] = int(token)
    require(path, df, [k for k in keys if k != column], [(column, bad, problems.get)])
    return values


Check = tuple[str, np.ndarray, Callable[[int], str]]  # (column, bad rows (R,), problem of row i)


def row_number(df: pd.DataFrame, i: int) -> int:
    """The line of the file on which data row i of a table read by `read_table` starts."""
    lines = df.attrs.get("line")
    return int(lines[i]) if lines is not None else i + 2


def _record_lines(path: Path) -> np.ndarray | None:
    """The starting line of every data row (R,), where a quoted cell spans lines; None where no
    cell is quoted, so that rows and lines coincide (the usual case, found without parsing)."""
    with open(path, "rb") as f:
        if not any(b'"' in chunk for chunk in iter(lambda: f.read(1 << 20), b"")):
            return None
    with open(path, newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f)
        next(reader, None)  # the header
        starts, line = [], reader.line_num
        for _ in reader:  # only files with quotes come here: a loop over their records is acceptable
            starts.append(line + 1)
            line = reader.line_num
    return np.asarray(starts, dtype=np.int64)


def require(path: Path, df: pd.DataFrame, keys: Sequence[str], checks: Sequence[Check], *,
            raising: bool = True) -> DataError | None:
    """Raise (or return) a `DataError` for the first row, in file order, that fails one of `checks`.

    Each check is (column, bad (R,) bool, problem(row index) -> text); on a tie the first check wins.
    """
    first = None
    for column, bad, problem in checks:
        hit = np.flatnonzero(bad)
        if len(hit) and (first is None or hit[0] < first[0]):
            first = (int(hit[0]), column, problem)
    if first is None:
        return None
    i, column, problem = first
    err = DataError(f"row {row_number(df, i)}{_context(df, i, keys)}: column '{column}': {problem(i)}", file=str(path))
    if raising:
        raise err
    return err


def vehicle_rows(path: Path, df: pd.DataFrame, keys: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Order the rows by (id, frame) and check that each id's frames are unique and consecutive.

    Returns the order (R,) and the row offsets (N + 1,) of the vehicles in that order.
    """
    frame, vid = df["frame"].to_numpy(), df["id"].to_numpy()
    order = np.lexsort((frame, vid))
    f, v = frame[order], vid[order]
    same = v[1:] == v[:-1]
    step = f[1:] - f[:-1]
    bad = np.zeros(len(df), dtype=bool)
    bad[order[1:][same & (step != 1)]] = True
    back = np.empty(len(df), dtype=np.int64)
    back[order[1:]] = order[:-1]  # the row before each row of the same id, in frame order

    def problem(i: int) -> str:
        j = back[i]
        if frame[j] == frame[i]:
            return f"duplicate of row {row_number(df, j)} (the same frame and id)"
        return f"the frames of id {vid[i]} jump from {frame[j]} to {frame[i]}; an id's frames must be consecutive"

    require(path, df, keys, [("frame", bad, problem)])
    starts = np.flatnonzero(np.r_[True, ~same])
    return order, np.r_[starts, len(df)].astype(np.int64)


def _check_header(path: Path, got: list[str], expected: list[str]) -> None:
    twice = [c for k, c in enumerate(got) if c in got[:k]]
    if twice:
        raise DataError(f"row 1: column {got.index(twice[0], got.index(twice[0]) + 1) + 1} repeats the name "
                        f"'{twice[0]}'; every column needs a name of its own", file=str(path))
    missing = [c for c in expected if c not in got]
    extra = [c for c in got if c not in expected]
    if missing or extra:
        parts = ([f"missing column(s) {_names(missing)}"] if missing else []) + \
                ([f"unexpected column(s) {_names(extra)}"] if extra else [])
        raise DataError(f"row 1: {'; '.join(parts)}", file=str(path))
    if got != expected:
        k = next(k for k, (a, b) in enumerate(zip(got, expected)) if a != b)
        raise DataError(f"row 1: column {k + 1} is '{got[k]}' where '{expected[k]}' belongs; the columns must be in "
                        f"the order {', '.join(expected)}", file=str(path))


def first_line(path: Path) -> str:
    """The header of a CSV file; a `DataError` when the file is not UTF-8 text (a byte-order mark
    is allowed) or cannot be read."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            line = f.readline()
            f.read(1 << 16)  # a binary file usually shows itself in its first bytes
    except UnicodeDecodeError as err:
        raise DataError(f"not UTF-8 text (byte 0x{err.object[err.start]:02x} at offset {err.start}); expected a "
                        "CSV file", file=str(path)) from None
    except OSError as err:
        raise DataError(f"cannot read the file: {err.strerror}", file=str(path)) from None
    return line.rstrip("\r\n")


def _names(cols: list[str]) -> str:
    return ", ".join(repr(c) for c in cols)


def _context(df: pd.DataFrame, i: int, keys: Sequence[str]) -> str:
    parts = []
    for k in keys:
        v = df[k].iat[i]
        if isinstance(v, (float, np.floating)):
            if not np.isfinite(v) or v != round(v):
                continue
            v = int(v)
        if isinstance(v, str) and not v:
            continue
        parts.append(f"{k} {v}")
    return f" ({', '.join(parts)})" if parts else ""


def _problem(token: str, kind: str) -> str:
    if token == "":
        return "missing value"
    if kind == "number?":
        return f"expected a number or nothing, got {token!r}"
    try:
        if "_" in token:  # Python's float reads 1_000; a CSV cell does not
            raise ValueError(token)
        value = float(token)
    except ValueError:
        return f"expected {'a whole' if kind == 'int' else 'a'} number, got {token!r}"
    if np.isnan(value):
        return f"expected a number, got {token!r}"
    if np.isinf(value):
        return f"expected a finite number, got {token!r}"
    return f"expected a whole number, got {token!r}"


def _token_problem(raw: pd.DataFrame, column: str, kind: str) -> Callable[[int], str]:
    def problem(i: int) -> str:
        token = raw[column].iat[i]
        return _problem(token.strip() if isinstance(token, str) else "", kind)  # a blank line has no text at all
    return problem


def _raw_problem(path: Path, column: str, kind: str) -> Callable[[int], str]:
    """The problem of one cell, told from its text (read again only when there is an error)."""
    return lambda i: _token_problem(pd.read_csv(path, usecols=[column], dtype=str, keep_default_na=False,
                                                skip_blank_lines=False), column, kind)(i)
