"""`stlkit simulate RECORDING`: drive an ego through recorded traffic with a planner, and report the episode.

Writes into --out: `episode.csv` with `episode.road.json` (the plain trajectory format, the ego among
the other vehicles, ready for `stlkit check`), `summary.json` (also printed), `episode.png` (the road,
the vehicles, the ego's path and the candidate fan at a few replanning steps) and, with --animate,
`episode.gif`.

The ego is added to the recording at a drawn start (the seed's), or takes over a recorded vehicle
(`--replace ID`), so that a situation built by hand and written as a recording can be driven as it
is; `--reactive` lets the other vehicles react to it; `--critic shipped` drives the experiment's
learned planner: the critics that ship in the package with its weight, on its base planner (the
rule book first, with its horizon, unless --horizon says otherwise).
"""

HELP = "drive an ego through a recording with the baseline planner (and trained critics); write the episode, a summary and a picture"
EXTRA, REQUIRES = "planner", ("gymnasium",)  # the install extra the command needs, and what it brings


def add_arguments(p) -> None:
    p.add_argument("recording", metavar="RECORDING", help="NN_tracks.csv (highD) or a plain trajectory .csv")
    p.add_argument("--planner", choices=("baseline",), default="baseline",
                   help="baseline: standard costs and the immediate rule-robustness cost (default)")
    p.add_argument("--critic", action="append", metavar="RUN_DIR[:WEIGHT]", default=[],
                   help="add a trained critic's value V to the cost as -WEIGHT*V (repeatable); a training run "
                        "folder or its critic.pt; WEIGHT defaults to the one the critic was trained with; "
                        "'shipped' drives the experiment's learned planner: the shipped critics with the "
                        "experiment's weight on its planner (the rule book first, a 3 s horizon, unless --horizon "
                        "is given); shipped:WEIGHT for another weight")
    p.add_argument("--seed", type=int, default=0, help="seed of the scenario, start, goal and sign (default 0)")
    p.add_argument("--out", metavar="DIR", default="simulation", help="output folder (default: simulation)")
    p.add_argument("--animate", action="store_true", help="also write an animated GIF (needs pillow)")
    p.add_argument("--direction", type=int, choices=(1, 2), help="only this highD driving direction")
    p.add_argument("--no-overtaking", type=float, metavar="X",
                   help="the no-overtaking sign at road-frame x = X [m]; "
                        "default: at a random x in 100–350 m")
    p.add_argument("--level", type=int, choices=(0, 1, 2, 3), default=1, help="sampling level (default 1)")
    p.add_argument("--rulebook", action="store_true", help="choose by the rule book first, then by cost")
    p.add_argument("--time-limit", type=float, default=40.0, metavar="SEC", help="episode time limit [s] (default 40)")
    p.add_argument("--horizon", metavar="SEC",
                   help=f"planning horizon [s], a multiple of 0.1 in [{HORIZON[0]:g}, {HORIZON[1]:g}] (default 2)")
    p.add_argument("--replace", metavar="ID",
                   help="the planner takes over recorded vehicle ID from its first frame, with its state; its "
                        "goal is the vehicle's last x, and the vehicle leaves the traffic (no start is drawn)")
    p.add_argument("--value-budget", type=float, metavar="COST",
                   help="the critics choose only among candidates that cost at most COST more, by the other terms, "
                        "than the choice without them (default: the shipped planner's with --critic shipped, "
                        "else unbounded)")
    p.add_argument("--reactive", action="store_true",
                   help="the other vehicles react: IDM + MOBIL of the generator from their recorded state")


HORIZON = (0.5, 10.0)  # [s] the horizons --horizon accepts: at least one replanning interval


def _critics(spec: str) -> list:
    """[(critic cost, weight)] from RUN_DIR[:WEIGHT], or those shipped in the package from shipped[:WEIGHT]."""
    import json
    import math
    from pathlib import Path

    from stlkit.errors import UsageError

    path, sep, weight = spec.rpartition(":") if ":" in spec else (spec, "", "")
    shipped = path == "shipped"
    if not shipped and not Path(path).exists():
        raise UsageError(f"--critic {spec!r}: no training run or checkpoint at {path}")
    w = None
    if sep:
        try:
            w = float(weight)
        except ValueError:
            raise UsageError(f"--critic {spec!r}: the weight {weight!r} is not a number") from None
        if not (math.isfinite(w) and w >= 0):
            raise UsageError(f"--critic {spec!r}: the weight must be a finite number of 0 or more, got {weight!r}")
    if shipped:
        return _shipped(spec, w)
    if w is None:
        config = Path(path) / "config.json" if Path(path).is_dir() else Path(path).with_name("config.json")
        w = json.loads(config.read_text()).get("value_weight", 0.1) if config.is_file() else 0.1
    from stlkit.learning.agent import load_critic_cost

    return [(load_critic_cost(path), w)]


def _shipped(spec: str, weight: float | None) -> list:
    """The shipped critics with the weight of the experiment they come from, as `stlkit.learning.experiment.planners`
    gives its learned planner (and `stlkit demo` drives it)."""
    import json

    from stlkit.errors import UsageError
    from stlkit.learning.experiment import SHIPPED, load_critics

    folders = {rule: SHIPPED / rule for rule in ("R_I2", "R_I6", "R_G1")}
    if not all((f / "critic.pt").exists() for f in folders.values()):
        raise UsageError(f"--critic {spec!r}: no critics are shipped in {SHIPPED}; run `stlkit experiment --out DIR "
                         "--ship` first")
    if weight is None:
        weight = float(json.loads((SHIPPED / "experiment.json").read_text())["critic_weight"])
    return [(critic, weight) for critic in load_critics(folders).values()]


def _shipped_planner() -> dict:
    """The planner the shipped critics were chosen with: {"rulebook": bool, "horizon": [s], "value_budget": cost or
    None} (critics shipped before the budget had none)."""
    import json

    from stlkit.learning.experiment import SHIPPED

    meta = json.loads((SHIPPED / "experiment.json").read_text())
    return {"value_budget": None, **meta.get("planner", {"rulebook": False, "horizon": 2.0})}


def _planner_config(args):
    """The planner's configuration from --level and --horizon; a bad horizon is a UsageError."""
    import math

    from stlkit.errors import UsageError
    from stlkit.planner.lattice import PlannerConfig

    if args.horizon is None:
        return PlannerConfig(level=args.level)
    try:
        h = float(args.horizon)
    except ValueError:
        h = math.nan
    ok = math.isfinite(h) and HORIZON[0] - 1e-9 <= h <= HORIZON[1] + 1e-9 and abs(h * 10 - round(h * 10)) < 1e-6
    if not ok:
        raise UsageError(f"--horizon must be a multiple of 0.1 s in [{HORIZON[0]:g}, {HORIZON[1]:g}] s, "
                         f"got {args.horizon!r}")
    return PlannerConfig(level=args.level, horizon=round(h * 10) / 10)


def _check_critic_reach(critics, config) -> None:
    """Each critic values points along a candidate; the horizon must reach the farthest of them."""
    from stlkit.errors import UsageError

    for critic, _ in critics:
        points = getattr(critic, "points", None)
        if points is not None and int(max(points)) > config.steps:
            raise UsageError(f"--horizon {config.horizon:g}: the critic {getattr(critic, 'name', '')} values states "
                             f"up to {int(max(points)) * config.dt:g} s along a candidate; give --horizon "
                             f"{int(max(points)) * config.dt:g} or more")


def run(args) -> int:
    import json
    from dataclasses import replace
    from pathlib import Path

    from stlkit.errors import UsageError

    if args.seed < 0:
        raise UsageError(f"--seed must be a non-negative integer, got {args.seed}")
    if not args.time_limit > 0:
        raise UsageError(f"--time-limit must be positive, got {args.time_limit}")
    if args.value_budget is not None and not 0 <= args.value_budget < float("inf"):
        raise UsageError(f"--value-budget must be a finite cost of 0 or more, got {args.value_budget}")
    config = _planner_config(args)

    from stlkit.planner.plan import baseline
    from stlkit.planner.sim import EnvConfig, ReplayEnv
    from stlkit.traffic.batch import with_signs
    from stlkit.traffic.files import write_text
    from stlkit.traffic.plaincsv import write_plain
    from stlkit.traffic.recordings import read_scenarios, recording_files

    if Path(args.recording).is_dir():
        raise UsageError(f"{args.recording}: give one recording file, not a folder")
    path = recording_files(args.recording)[0]
    scenarios = read_scenarios(path)
    if args.direction is not None:
        scenarios = [s for s in scenarios if s.source.get("direction") == args.direction]
        if not scenarios:
            raise UsageError(f"{path}: the recording has no vehicles in driving direction {args.direction}")
    if args.no_overtaking is not None:
        scenarios = [with_signs(s, [(args.no_overtaking, None)]) for s in scenarios]
    scenarios = [s for s in scenarios if s.traffic.num_vehicles]
    if not scenarios:
        raise UsageError(f"{path}: the recording holds no vehicles")

    critics = [c for spec in args.critic for c in _critics(spec)]
    rulebook, budget = args.rulebook, args.value_budget
    if any(spec.split(":")[0] == "shipped" for spec in args.critic):  # the learned planner as the experiment built it
        base = _shipped_planner()
        rulebook = rulebook or base["rulebook"]
        budget = base["value_budget"] if budget is None else budget
        if args.horizon is None:
            config = replace(config, horizon=float(base["horizon"]))
    _check_critic_reach(critics, config)
    planner = baseline(config, rulebook_mode=rulebook, critics=critics, value_budget=budget)
    env_config = EnvConfig(time_limit=args.time_limit, traffic="reactive" if args.reactive else "replay")
    if args.replace is not None:
        scenarios = [_replaced(scenarios, _vehicle_id(args.replace), path, env_config, config)]
    env = ReplayEnv(scenarios, planner, env_config)
    obs, info = env.reset(seed=args.seed)  # the cutter's TraceError names what does not fit
    fans = []  # (episode sample, x (B, K), y (B, K), valid (B,), chosen index) per replanning step
    done = False
    while not done:  # one iteration per replanning interval
        sample = info["frame"][-1]
        obs, _, terminated, truncated, info = env.step(None)
        plan = info["plan"]
        fans.append((int(sample), plan.candidates.x, plan.candidates.y, plan.selection.valid, plan.selection.index))
        done = terminated or truncated

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    episode = env.episode()
    write_plain(replace(episode, source={**episode.source, "recording": str(path)}), out / "episode.csv")
    summary = _summary(env, info, path, args, fans)
    summary["files"] = {"episode": str(out / "episode.csv"), "summary": str(out / "summary.json"),
                        "picture": str(out / "episode.png")}
    _picture(env, fans, out / "episode.png")
    if args.animate:
        summary["files"]["animation"] = str(out / "episode.gif")
        _animation(env, fans, out / "episode.gif")
    write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    _print(summary)
    return 0


def _vehicle_id(text: str) -> int:
    from stlkit.errors import UsageError

    try:
        return int(text)
    except ValueError:
        raise UsageError(f"--replace takes a vehicle id (an integer), got {text!r}") from None


def _replaced(scenarios, vehicle_id: int, path, env_config, config):
    """The training scenario in which the ego takes over vehicle `vehicle_id` of whichever direction holds it."""
    from stlkit.errors import StlError, UsageError
    from stlkit.planner.replace import replaced

    holding = [s for s in scenarios if vehicle_id in set(s.traffic.ids.tolist())]
    if not holding:
        ids = sorted(i for s in scenarios for i in s.traffic.ids.tolist())
        raise UsageError(f"--replace {vehicle_id}: no vehicle {vehicle_id} in the recording (ids {ids[0]}–{ids[-1]})",
                         file=str(path))
    try:
        return replaced(holding[0], vehicle_id, env_config.time_limit + config.horizon,
                        config.horizon + config.replan_interval, config.length, config.width)
    except StlError as err:
        raise err.located(file=str(path)) from None


def _summary(env, info, path, args, fans) -> dict:
    import numpy as np

    from stlkit.planner.attribution import count

    setup, dt = env.setup, env.dt
    n = len(env.trajectory["x"])
    rules = {}
    for name, rho in env.robustness.items():
        bad = np.flatnonzero(rho < 0)
        rules[name] = {"robustness": round(float(rho.min()), 6), "satisfied": not len(bad),
                       "first_violation_s": round(float(bad[0] * dt), 6) if len(bad) else None}
    collided = info["collision"]
    source = env.scenario.source
    replaced = source.get("replaced")
    ego = env.trajectory
    start = {"t_s": round(source["start_s"] if replaced is not None else setup.t0 * dt, 6),
             "x": round(setup.ego.x, 3), "y": round(setup.ego.y, 3), "speed": setup.ego.speed,
             **({"vy": round(float(ego["vy"][0]), 6), "ax": round(float(ego["ax"][0]), 6),
                 "ay": round(float(ego["ay"][0]), 6)} if replaced is not None else {})}
    tally = count(info["collisions"])
    return {"recording": str(path), "direction": source.get("direction"),
            "scenario": source.get("scenario_index"), "seed": args.seed, "planner": args.planner,
            "traffic": env.config.traffic, "horizon_s": env.planner.config.horizon,
            "rulebook": env.planner.rulebook_mode, "replaced": replaced,
            "ego_id": env.ego_id, "start": start, "goal_x": round(setup.goal_x, 3),
            "signs": [{"kind": s.kind, "x": round(s.x, 3)} for s in env.scenario.road.signs],
            "steps": len(fans), "duration_s": round((n - 1) * dt, 6), "termination": info["termination"],
            "goal_reached": info["termination"] == "goal", "collisions": int(collided),
            "ego_at_fault_collisions": int(tally["ego_at_fault"] > 0),
            "collision_details": info["collisions"],
            "fallbacks": int(sum(f[4] < 0 for f in fans)), "rules": rules}


def _print(summary: dict) -> None:
    print(f"{summary['recording']}: ego {summary['ego_id']} from x = {summary['start']['x']:.1f} m at "
          f"t = {summary['start']['t_s']:.1f} s to x = {summary['goal_x']:.1f} m")
    print(f"  {summary['termination']} after {summary['duration_s']:.1f} s ({summary['steps']} replanning steps); "
          f"goal reached: {'yes' if summary['goal_reached'] else 'no'}; collisions: {summary['collisions']} "
          f"(ego at fault: {summary['ego_at_fault_collisions']}); fallbacks: {summary['fallbacks']}")
    for c in summary["collision_details"]:
        print(f"  collision with vehicle {c['other']} at {c['frame']}: {c['kind']}, "
              + ("the ego's fault" if c["ego_at_fault"] else "not the ego's fault"))
    for name, r in summary["rules"].items():
        verdict = "ok" if r["satisfied"] else f"violated from {r['first_violation_s']:.1f} s"
        print(f"  {name:<6} robustness {r['robustness']:+.4f}  {verdict}")
    print("  wrote " + ", ".join(summary["files"].values()))


# --------------------------------------------------------------------------- pictures


def _scene(ax, env, lo: float, hi: float) -> None:
    """Lane bounds, the no-overtaking zones and the goal between x = lo and hi [m]."""
    from stlkit.traffic.predicates import no_overtaking_zones

    road = env.scenario.road
    for i, b in enumerate(road.bounds):
        outer = i in (0, len(road.bounds) - 1)
        ax.plot([lo, hi], [b, b], color="k", lw=1.2 if outer else 0.6, ls="-" if outer else (0, (6, 6)))
    detection = next(iter(env.monitor.evaluators.values())).params["detection_range"]
    for start, end in no_overtaking_zones(road, detection):
        ax.axvspan(max(start, lo), min(end, hi), color="tab:orange", alpha=0.08, lw=0)
    for s in road.signs:
        ax.axvline(s.x, color="tab:red" if s.kind == "no_overtaking" else "tab:green", lw=1.5)
    ax.axvline(env.setup.goal_x, color="tab:purple", lw=1, ls=":")
    ax.set_xlim(lo, hi)
    ax.set_ylim(road.bounds[0] - 1.0, road.bounds[-1] + 1.0)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _boxes(ax, x, y, heading, length, width, **style) -> None:
    """Rotated rectangles centred at (x, y), one per vehicle."""
    import numpy as np
    from matplotlib.patches import Rectangle

    for xi, yi, hi, li, wi in zip(x, y, heading, length, width):  # a picture's handful of vehicles
        ax.add_patch(Rectangle((xi - li / 2, yi - wi / 2), li, wi, angle=float(np.degrees(hi)),
                               rotation_point="center", **style))


def _fan(ax, fan, chosen_only: bool = False) -> None:
    import numpy as np

    _, x, y, valid, index = fan
    if not chosen_only:
        bad = ~np.asarray(valid)
        ax.plot(x[bad].T, y[bad].T, color="tab:red", lw=0.3, alpha=0.25)
        ax.plot(x[~bad].T, y[~bad].T, color="0.45", lw=0.3, alpha=0.5)
    if index >= 0:
        ax.plot(x[index], y[index], color="tab:blue", lw=2.0)


def _picture(env, fans, path) -> None:
    import matplotlib

    from stlkit.traffic.files import replacing

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ego = env.trajectory
    pc = env.planner.config
    lo, hi = float(ego["x"].min()) - 30.0, max(float(ego["x"].max()), env.setup.goal_x) + 30.0
    fig, ax = plt.subplots(figsize=(15, 3.8))
    _scene(ax, env, lo, hi)
    episode = env.episode()
    tr = episode.traffic
    shown = np.linspace(0, len(fans) - 1, min(4, len(fans))).round().astype(int) if fans else []
    for j, k in enumerate(shown):  # a few replanning steps
        sample = fans[k][0]
        d = tr.window(sample, sample + 1)
        x = ego["x"][sample]
        others = d.present[:, 0] & (d.ids != env.ego_id) & (d.x[:, 0] > x - 30.0) & (d.x[:, 0] < x + 70.0)
        alpha = 0.25 + 0.5 * (j + 1) / len(shown)
        _boxes(ax, d.x[others, 0], d.y[others, 0], d.heading[others, 0], d.length[others], d.width[others],
               facecolor="0.6", edgecolor="0.2", alpha=alpha)
        _fan(ax, fans[k])
        _boxes(ax, [x], [ego["y"][sample]], [ego["heading"][sample]], [pc.length], [pc.width], facecolor="tab:blue",
               alpha=alpha)
        ax.annotate(f"{sample * env.dt:.1f} s", (ego["x"][sample], ego["y"][sample] + 1.2), fontsize=7, ha="center")
    for k in range(tr.num_vehicles):  # the other vehicles' paths, one line each
        rows = slice(tr.offsets[k], tr.offsets[k + 1])
        if tr.ids[k] != env.ego_id:
            ax.plot(tr.x[rows], tr.y[rows], color="0.7", lw=0.6)
    ax.plot(ego["x"], ego["y"], color="tab:blue", lw=1.2, label="ego")
    when = ", ".join(f"{fans[k][0] * env.dt:.1f}" for k in shown)
    ax.set_title(f"ego {env.ego_id}: {len(fans)} replanning steps; candidate fans at {when} s "
                 "(grey: valid, red: infeasible or colliding, blue: chosen)", fontsize=9, loc="left")
    fig.tight_layout()
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)


def _animation(env, fans, path) -> None:
    import importlib.util

    from stlkit.errors import UsageError

    if importlib.util.find_spec("PIL") is None:
        raise UsageError("--animate writes a GIF with pillow, which is not installed (pip install pillow)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    ego = env.trajectory
    tr = env.episode().traffic
    pc = env.planner.config
    fig, ax = plt.subplots(figsize=(10, 3.2))

    def frame(k):
        ax.clear()
        sample = fans[k][0]
        x = float(ego["x"][sample])
        _scene(ax, env, x - 60.0, x + 120.0)
        d = tr.window(sample, sample + 1)
        others = d.present[:, 0] & (d.ids != env.ego_id)
        _boxes(ax, d.x[others, 0], d.y[others, 0], d.heading[others, 0], d.length[others], d.width[others],
               facecolor="0.6", edgecolor="0.2")
        _fan(ax, fans[k])
        _boxes(ax, [x], [ego["y"][sample]], [ego["heading"][sample]], [pc.length], [pc.width], facecolor="tab:blue")
        ax.set_title(f"t = {sample * env.dt:.1f} s, v = {ego['v'][sample]:.1f} m/s", fontsize=9, loc="left")

    fig.subplots_adjust(bottom=0.18)
    anim = FuncAnimation(fig, frame, frames=len(fans))
    anim.save(path, writer=PillowWriter(fps=round(1.0 / pc.replan_interval)))
    plt.close(fig)
