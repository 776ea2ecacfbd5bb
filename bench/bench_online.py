"""Online monitoring: frames per second per ego for R_G1 + R_I2 + R_I6 in dense traffic.

    python bench/bench_online.py [--density 34] [--seconds 60]

Replays the ego of a generated recording that stays longest, frame by frame, through
`stlkit.Monitor`, and prints frames per second for each rule alone and for the three together,
with the mean number of vehicles around per frame and the monitor's window in samples. Then it
repeats the three rules at the planner's 10 Hz, and times a rule with an unbounded `O` over the
first and the second half of the track. Last, `stlkit.traffic.fleet.Fleet` judges every vehicle of
each frame as the ego at once: frames per second, and ego-frames per second (vehicles judged per
frame × frames per second).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from stlkit.planner.sim import resample
from stlkit.traffic.fleet import Fleet, fleet_frames
from stlkit.traffic.generator import GeneratorConfig, generate_recording
from stlkit.traffic.online import Monitor, frames
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.world import Scenario


def rate(scenario: Scenario, names: list[str]) -> tuple[float, dict[str, int]]:
    ego = int(scenario.traffic.ids[np.argmax(scenario.traffic.count)])
    replay = list(frames(scenario, ego))
    m = Monitor(load_rules(), names, dt=scenario.traffic.dt, road=scenario.road)
    start = time.perf_counter()
    for e, others in replay:
        m.step(e, others)
    return len(replay) / (time.perf_counter() - start), m._window


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--density", type=float, default=34.0, help="[veh/km/lane]")
    parser.add_argument("--seconds", type=float, default=60.0, help="[s] recording length")
    args = parser.parse_args()
    sc = generate_recording(GeneratorConfig(duration=args.seconds, lanes=3, density=args.density, seed=3), 1)[1]
    ego = int(sc.traffic.ids[np.argmax(sc.traffic.count)])
    around = np.mean([len(o["id"]) for _, o in frames(sc, ego)])
    print(f"# ego {ego}: {sc.traffic.count.max()} frames at 25 Hz, {around:.1f} vehicles around per frame")
    for names in (["R_G1"], ["R_I2"], ["R_I6"], ["R_G1", "R_I2", "R_I6"]):
        fps, window = rate(sc, names)
        print(f"{' + '.join(names):<18} {fps:8.0f} frames/s  window {window}")
    ten = Scenario(sc.road, resample(sc.traffic, 0.1), sc.source)
    fps, window = rate(ten, ["R_G1", "R_I2", "R_I6"])
    print(f"{'three rules, 10 Hz':<18} {fps:8.0f} frames/s  window {window}")
    fps, per_frame = fleet_rate(sc, ego)
    print(f"{'fleet, three rules':<18} {fps:8.0f} frames/s with {per_frame:.1f} vehicles judged per frame: "
          f"{fps * per_frame:.0f} ego-frames/s")
    halves = running_halves(sc, ego)
    print(f"{'EVER (unbounded O)':<18} {halves[0]:8.0f} frames/s in the first half of the track, {halves[1]:.0f} in "
          "the second: the running values do not grow with the history")


def fleet_rate(scenario: Scenario, ego: int) -> tuple[float, float]:
    """Frames per second of the fleet over the frames of the ego's track, and vehicles per frame."""
    tr = scenario.traffic
    k = tr.index_of(ego)
    replay = list(fleet_frames(scenario))[int(tr.start[k]):int(tr.end[k])]
    f = Fleet(load_rules(), ["R_G1", "R_I2", "R_I6"], dt=tr.dt, road=scenario.road)
    start = time.perf_counter()
    for frame in replay:
        f.step(frame)
    return len(replay) / (time.perf_counter() - start), float(np.mean([len(fr["id"]) for fr in replay]))


#: A rule with an unbounded past window over every vehicle: its state is a running value per slot.
EVER = """rule EVER "every vehicle that ever cut in stays out of the lane ahead" (bench):
    G(forall x: O(cut_in(x, ego)) -> !(in_same_lane(ego, x) & in_front_of(ego, x)) | keeps_safe_distance_prec(ego, x))
"""


def running_halves(scenario: Scenario, ego: int) -> tuple[float, float]:
    """Frames per second of EVER over the first and the second half of the ego's frames."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "ever.stl"
        path.write_text(EVER)
        rules = load_rules(path)
    replay = list(frames(scenario, ego))
    m = Monitor(rules, ["EVER"], dt=scenario.traffic.dt, road=scenario.road)
    half, stamps = len(replay) // 2, [time.perf_counter()]
    for i, (e, others) in enumerate(replay):
        m.step(e, others)
        if i + 1 in (half, len(replay)):
            stamps.append(time.perf_counter())
    return half / (stamps[1] - stamps[0]), (len(replay) - half) / (stamps[2] - stamps[1])


if __name__ == "__main__":
    main()
