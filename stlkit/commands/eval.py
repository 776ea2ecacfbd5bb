"""`stlkit eval FORMULA signals.csv --dt 0.1`: robustness of a formula over a CSV of signals."""

HELP = "evaluate a formula over a CSV of named signal columns and print its robustness"


def add_arguments(p) -> None:
    p.add_argument("formula", help='the formula, e.g. "G[0, 2](speed < 30)"')
    p.add_argument("signals", metavar="CSV", help="one column per signal, one row per sample")
    p.add_argument("--dt", type=float, required=True, help="sample period [s]")
    p.add_argument("--rules", metavar="FILE", help="a rule file whose params and defs the formula may use")
    p.add_argument("--out", metavar="CSV", help="write the robustness signal here instead of printing it")


def run(args) -> int:
    import numpy as np
    import pandas as pd

    from stlkit.compile import compile_formula
    from stlkit.errors import DataError, UsageError
    from stlkit.registry import Registry

    if not args.dt > 0:
        raise UsageError(f"--dt must be a positive number of seconds, got {args.dt}")
    try:
        frame = pd.read_csv(args.signals)
    except FileNotFoundError:
        raise DataError("file not found", file=args.signals) from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise DataError(f"not a readable CSV: {str(err).strip()}", file=args.signals) from None
    if frame.empty:
        raise DataError("the CSV holds no samples", file=args.signals)
    signals = {}
    for name in frame.columns:
        values = pd.to_numeric(frame[name], errors="coerce")
        bad = values.isna() & frame[name].notna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise DataError(f"row {row + 2}: column {name!r}: expected a number, got {frame[name].iloc[row]!r}",
                            file=args.signals)
        signals[str(name).strip()] = values.to_numpy(dtype=float)
    params, defs = {}, {}
    if args.rules:
        from stlkit.program import load_rules

        rs = load_rules(args.rules, registry=Registry())
        params, defs = rs.param_values(), rs.defs
    evaluator = compile_formula(args.formula, args.dt, registry=Registry(), params=params, defs=defs,
                                signals=list(signals))
    rho = evaluator(signals)
    out = pd.DataFrame({"t": np.arange(len(rho)) * args.dt, "robustness": rho})
    if args.out:
        out.to_csv(args.out, index=False)
        print(f"wrote {len(rho)} samples to {args.out}; robustness at t=0: {rho[0]:.6g}")
    else:
        print(out.to_string(index=False))
    return 0
