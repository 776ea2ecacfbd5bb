"""`stlkit train --rule R_I6 --steps 20000 --out runs/i6`: train the critic of one rule.

The options are the fields of `stlkit.learning.args.Args`: their defaults, types and help.
"""

from __future__ import annotations

HELP = "train the critic of one rule: the planner drives, the critic learns V(s) from rule-robustness rewards"
EXTRA, REQUIRES = "learning", ("torch", "gymnasium")  # the install extra the command needs, and what it brings


def add_arguments(p) -> None:
    import dataclasses
    from pathlib import Path

    from stlkit.learning.args import Args

    types = {"int": int, "float": float, "str": str}
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        doc = f.metadata["help"]
        if f.type == "bool":
            p.add_argument(flag, dest=f.name, action="store_true", help=doc)
            continue
        kind = types.get(f.type.split(" | ")[0], str)  # paths arrive as text; Args makes them Paths
        metavar = "DIR" if "Path" in f.type else {"seed": "S", "rule": "RULE"}.get(
            f.name, "N" if f.type == "int" else "X")
        default = str(f.default) if isinstance(f.default, Path) else f.default
        shown = "" if default is None else f" (default: {default})"
        p.add_argument(flag, dest=f.name, type=kind, default=default, metavar=metavar,
                       help=doc.replace("%", "%%") + shown)


def run(args) -> int:
    import dataclasses

    from stlkit.learning.args import Args
    from stlkit.learning.train import read_metrics, train

    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(Args)}
    run_dir = train(Args(**values))
    rows = read_metrics(run_dir / "metrics.csv")
    last = rows[-1] if rows else {}
    number = lambda key: float(last.get(key) or "nan")  # noqa: E731
    print(f"{run_dir}: {last.get('step', 0)} steps; explained variance {number('explained_variance'):.3f}, "
          f"episode reward mean {number('episode_reward_mean'):.1f}")
    print(f"  critic: {run_dir / 'critic.pt'}; curves: {run_dir / 'curves.png'}")
    return 0
