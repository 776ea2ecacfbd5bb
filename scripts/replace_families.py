"""Drive scenario-family members written as highD recordings with `stlkit simulate --replace`, two planners each.

Each member of the truck-and-sign and cut-in families (of a seed the experiment does not use) is written
as a highD recording with its ego as a recorded vehicle (`stlkit.learning.families.as_recording`); then
`stlkit simulate REC --replace ID --no-overtaking X` drives it once with the rule-book planner (3 s) and
once with the shipped learned planner (`--critic shipped`); a member without a sign gets it at the road's end. Prints, per planner, how many episodes break
R_I6 and R_G1, how many end in an ego-at-fault collision and how many reach the goal, and the members on
which the two differ; writes every summary to OUT/results.json.

    python scripts/replace_families.py --seed 7 --trucks 16 --cut-ins 8 --out out/replace
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
from pathlib import Path

from stlkit.cli import main as stlkit
from stlkit.learning.families import as_recording, family
from stlkit.traffic.io import read_scenarios, write_recording

PLANNERS = {"rulebook 3 s": ["--rulebook", "--horizon", "3"], "learned": ["--critic", "shipped"]}


def written(member, folder: Path, number: int) -> tuple[Path, int, float]:
    """The member as highD recording `number`, the id of its ego there, and the sign's x in the file's road frame."""
    scenario, ego = as_recording(member)
    path = folder / f"{number:02d}_tracks.csv"
    write_recording([scenario], path)
    read = read_scenarios(path)
    sc = next(s for s in read if ego in set(s.traffic.ids.tolist()))
    tr = sc.traffic
    shift = float(tr.x[tr.offsets[tr.index_of(ego)]]) - member.scenario.ego.x  # the file's frame against the member's
    # A member without a sign (a cut-in) gets it at the road's end, beyond its goal: simulate would draw one.
    sign_x = member.scenario.sign_x + shift if math.isfinite(member.scenario.sign_x) else sc.road.x_max
    return path, ego, sign_x


def drive(path: Path, ego: int, sign_x: float, options: list[str], out: Path) -> dict:
    with contextlib.redirect_stdout(io.StringIO()):
        code = stlkit(["simulate", str(path), "--replace", str(ego), "--no-overtaking", f"{sign_x:.3f}",
                       "--out", str(out), *options])
    if code != 0:
        raise SystemExit(f"stlkit simulate failed on {path}")
    return json.loads((out / "summary.json").read_text())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--trucks", type=int, default=16)
    p.add_argument("--cut-ins", type=int, default=8)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--critics", type=Path, help="a folder of critic runs, one per rule (an experiment's "
                   "seeds/S/critics), driven on the rule-book planner (3 s) instead of the shipped critics")
    p.add_argument("--weight", type=float, help="their weight, with --critics")
    a = p.parse_args()
    if a.critics is not None:
        if a.weight is None:
            p.error("--critics needs --weight")
        PLANNERS["learned"] = [*PLANNERS["rulebook 3 s"], *(x for run in sorted(a.critics.iterdir()) if run.is_dir()
                                                          for x in ("--critic", f"{run}:{a.weight:g}"))]
    a.out.mkdir(parents=True, exist_ok=True)
    members = family("truck_and_sign", a.trucks, a.seed) + family("cut_in", a.cut_ins, a.seed)
    results = []
    for k, m in enumerate(members, 1):  # a loop over the members, each a recording
        path, ego, sign_x = written(m, a.out, k)
        runs = {name: drive(path, ego, sign_x, options, a.out / f"{k:02d}_{i}") for i, (name, options)
                in enumerate(PLANNERS.items())}
        results.append({"member": f"{m.family} {m.index}", "recording": path.name, "ego": ego, "sign_x": sign_x,
                        "summaries": runs})
    (a.out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    for name in PLANNERS:
        s = [r["summaries"][name] for r in results]
        print(f"{name:>13}: R_I6 broken {sum(not x['rules']['R_I6']['satisfied'] for x in s)}, "
              f"R_G1 broken {sum(not x['rules']['R_G1']['satisfied'] for x in s)}, "
              f"ego-at-fault collisions {sum(x['ego_at_fault_collisions'] for x in s)}, "
              f"goal reached {sum(x['goal_reached'] for x in s)} of {len(s)}")
    for r in results:
        a_, b_ = (r["summaries"][n]["rules"] for n in PLANNERS)
        if any(a_[rule]["satisfied"] != b_[rule]["satisfied"] for rule in a_):
            print(f"  {r['member']}: " + ", ".join(f"{rule} {'kept' if a_[rule]['satisfied'] else 'broken'} → "
                                                  f"{'kept' if b_[rule]['satisfied'] else 'broken'}" for rule in a_))


if __name__ == "__main__":
    main()
