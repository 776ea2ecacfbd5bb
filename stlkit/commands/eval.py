"""`stlkit eval FORMULA signals.csv [--dt 0.1]`: robustness of a formula over a CSV of signals.

The time axis is the CSV's `t` or `time` column [s] (strictly increasing, evenly spaced; its step
is dt), or, for a CSV without one, k * --dt.
"""

HELP = "evaluate a formula over a CSV of named signal columns and print its robustness"

#: names of the time column, in the order they are looked for (case-sensitive).
TIME_COLUMNS = ("t", "time")
#: relative tolerance, of the mean step, on each step of a time column and on --dt against it.
STEP_RTOL = 1e-6


def add_arguments(p) -> None:
    p.add_argument("formula", help='the formula, e.g. "G[0, 2](speed < 30)"')
    p.add_argument("signals", metavar="CSV", help="one column per signal, one row per sample")
    p.add_argument("--dt", type=float,
                   help="sample period [s], for a CSV without a 't' or 'time' column (with one, its step is dt)")
    p.add_argument("--rules", metavar="FILE", help="a rule file whose params and defs the formula may use")
    p.add_argument("--out", metavar="CSV", help="write the robustness signal here instead of printing it")


def run(args) -> int:
    import math

    import numpy as np
    import pandas as pd

    from stlkit.errors import DataError, UsageError
    from stlkit.lang.compile import compile_formula
    from stlkit.lang.registry import Registry
    from stlkit.traffic.files import check_output, replacing

    if args.out:
        check_output(args.out, "--out", (".csv",))
    if args.dt is not None and not (args.dt > 0 and math.isfinite(args.dt)):
        raise UsageError(f"--dt must be a positive number of seconds, got {args.dt}")
    try:
        frame = pd.read_csv(args.signals)
    except FileNotFoundError:
        raise DataError("file not found", file=args.signals) from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise DataError(f"not a readable CSV: {str(err).strip()}", file=args.signals) from None
    if frame.empty:
        raise DataError("the CSV holds no samples", file=args.signals)
    columns = {}
    for name in frame.columns:
        values = pd.to_numeric(frame[name], errors="coerce")
        bad = values.isna() & frame[name].notna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise DataError(f"row {row + 2}: column {name!r}: expected a number, got {frame[name].iloc[row]!r}",
                            file=args.signals)
        columns[str(name).strip()] = values.to_numpy(dtype=float)
    time_names = [n for n in TIME_COLUMNS if n in columns]
    if len(time_names) > 1:
        raise UsageError("the CSV has both a 't' and a 'time' column; keep one of them as the time axis [s]",
                         file=args.signals)
    if time_names:
        tname = time_names[0]
        times = columns.pop(tname)
        dt = _time_step(times, tname, args.signals)
        if dt is None:
            if args.dt is None:
                raise UsageError(f"the CSV has a single sample, so its time column {tname!r} gives no step; "
                                 "pass --dt", file=args.signals)
            dt = args.dt
        elif args.dt is not None:
            if abs(args.dt - dt) > STEP_RTOL * dt:
                raise UsageError(f"--dt {args.dt:g} disagrees with the time column {tname!r}, which steps by "
                                 f"{_fmt(dt, args.dt)} s; leave --dt out, it is only for a CSV without a "
                                 "time column", file=args.signals)
            dt = args.dt  # agrees with the column; the value as the user wrote it
    else:
        if args.dt is None:
            raise UsageError("the CSV has no time column: add a 't' column of sample times [s] or pass --dt",
                             file=args.signals)
        dt = args.dt
        times = None
    signals = columns
    params, defs = {}, {}
    if args.rules:
        from stlkit.lang.program import load_rules

        rs = load_rules(args.rules, registry=Registry())
        params, defs = rs.param_values(), rs.defs
    evaluator = compile_formula(args.formula, dt, registry=Registry(), params=params, defs=defs,
                                signals=list(signals))
    rho = evaluator(signals)
    out = pd.DataFrame({"t": times if times is not None else np.arange(len(rho)) * dt, "robustness": rho})
    if args.out:
        with replacing(args.out) as tmp:
            out.to_csv(tmp, index=False)
        print(f"wrote {len(rho)} samples to {args.out}; robustness at t=0: {rho[0]:.6g}")
    else:
        print(out.to_string(index=False))
    return 0


def _time_step(times, name: str, file: str) -> float | None:
    """The step [s] of an evenly spaced, strictly increasing time column; None for a single sample.

    Rows in messages are line numbers of the file (the header is row 1).
    """
    import numpy as np

    from stlkit.errors import DataError

    bad = np.flatnonzero(~np.isfinite(times))
    if bad.size:
        i = int(bad[0])
        got = "an empty cell" if np.isnan(times[i]) else f"{times[i]!r}"
        raise DataError(f"row {i + 2}: column {name!r}: expected a time in seconds, got {got}", file=file)
    if len(times) < 2:
        return None
    steps = np.diff(times)
    back = np.flatnonzero(steps <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise DataError(f"row {i + 2}: column {name!r}: the time goes from {_fmt(times[i - 1], times[i])} s to "
                        f"{_fmt(times[i], times[i - 1])} s; the time axis must be strictly increasing", file=file)
    mean = float(times[-1] - times[0]) / (len(times) - 1)
    typical = float(np.median(steps))
    uneven = np.flatnonzero(np.abs(steps - typical) > STEP_RTOL * mean)
    if uneven.size:
        j = int(uneven[0])
        where = "before" if j > 0 else "after"
        raise DataError(f"row {j + 3}: column {name!r}: the time steps by {_fmt(steps[j], typical)} s here but by "
                        f"{_fmt(typical, steps[j])} s {where}; the time axis must be evenly spaced", file=file)
    return mean


def _fmt(x: float, other: float) -> str:
    """`x` with the fewest significant digits (at least 6) that tell it apart from `other`."""
    for digits in range(6, 18):
        text, against = f"{x:.{digits}g}", f"{other:.{digits}g}"
        if text != against:
            return text
    return f"{x:.6g}"
