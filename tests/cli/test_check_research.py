"""`stlkit check` with rules of one's own: per-vehicle arithmetic, units, input columns, reports."""

import json

import numpy as np
import pandas as pd
import pytest

from stlkit.cli import main
from stlkit.testing import scenario_of
from stlkit.traffic.monitor import check
from stlkit.traffic.plaincsv import write_plain
from stlkit.traffic.report import COLUMNS, results_frame
from stlkit.traffic.rulefiles import builtin_rules_dir, load_rules
from tests.recordings import SHORT_WARM_UP

OWN = """
param t_h = 1 s                # [s] time headway
param v_close = 10 km/h        # [m/s] closing speed

rule HEADWAY "Keep a 1 s headway to whoever is ahead within 1 m laterally" (example):
    G(forall x: abs(x.y - ego.y) < 1 m & x.rear > ego.front -> x.rear - ego.front >= t_h * ego.vx)

rule DHW "highD distance headway, where there is a preceding vehicle" (example):
    G(dhw <= 0 m | dhw > 15 m)

rule CLOSING "Close in on no one ahead by more than 10 km/h" (example):
    G(forall x: abs(x.y - ego.y) < 1 m & x.x > ego.x -> ego.vx - x.vx < v_close)
"""


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def highd(tmp_path_factory):
    folder = tmp_path_factory.mktemp("highd")
    assert main(["generate", str(folder), "--recordings", "1", "--duration", "20", "--seed", "3",
                 "--warm-up", str(SHORT_WARM_UP)]) == 0
    return folder / "01_tracks.csv"


@pytest.fixture
def own(tmp_path):
    path = tmp_path / "own.stl"
    path.write_text(OWN)
    return path


def _independent(tracks: pd.DataFrame, meta: pd.DataFrame, rule: str) -> dict[int, pd.Series]:
    """Each ego's robustness per frame, from the highD columns with pandas, written from the rule text.

    In highD's image frame, direction 1 drives towards -x: road-frame differences along x are
    sx * (image difference) with sx = -1 there, lateral distances are the same.
    """
    df = tracks.merge(meta[["id", "drivingDirection"]], on="id")
    df["sx"] = np.where(df["drivingDirection"] == 1, -1.0, 1.0)
    df["cx"] = df["x"] + df["width"] / 2  # image centre
    df["cy"] = df["y"] + df["height"] / 2
    df["vx"] = df["sx"] * df["xVelocity"]
    out = {}
    if rule == "DHW":
        for ego, g in df.groupby("id"):
            out[ego] = pd.Series(np.maximum(0.0 - g["dhw"], g["dhw"] - 15.0).to_numpy(), index=g["frame"].to_numpy())
        return out
    pairs = df.merge(df, on=["frame", "drivingDirection"], suffixes=("", "_o"))
    pairs = pairs[pairs["id"] != pairs["id_o"]]
    dy = (pairs["cy_o"] - pairs["cy"]).abs()
    lateral = 1.0 - dy
    if rule == "HEADWAY":
        gap = pairs["sx"] * (pairs["cx_o"] - pairs["cx"]) - (pairs["width"] + pairs["width_o"]) / 2  # rear - front
        ante = np.minimum(lateral, gap)  # rear(x) > front(ego): rear - front
        cons = gap - 1.0 * pairs["vx"]
    else:  # CLOSING
        ahead = pairs["sx"] * (pairs["cx_o"] - pairs["cx"])
        ante = np.minimum(lateral, ahead)
        cons = 10 / 3.6 - (pairs["vx"] - pairs["vx_o"])
    pairs = pairs.assign(rho=np.maximum(-ante, cons))
    worst = pairs.groupby(["id", "frame"])["rho"].min()
    for ego, g in df.groupby("id"):
        s = pd.Series(np.inf, index=g["frame"].to_numpy())  # no one else on the road: vacuously kept
        if ego in worst.index.get_level_values(0):
            mine = worst.loc[ego]
            s.loc[mine.index] = mine.to_numpy()
        out[ego] = s
    return out


@pytest.mark.parametrize("rule", [pytest.param("HEADWAY", marks=pytest.mark.slow), "DHW",
                                  pytest.param("CLOSING", marks=pytest.mark.slow)])  # end to end: one in the quick loop
def test_own_rules_agree_frame_by_frame_with_pandas(capsys, highd, own, rule):
    code, out, err = run(capsys, "check", highd, "--rules", own, "--rule", rule, "--format", "json", "--trace")
    assert code in (0, 1), err
    doc = json.loads(out)
    tracks = pd.read_csv(highd)
    meta = pd.read_csv(highd.with_name("01_tracksMeta.csv"))
    expected = _independent(tracks, meta, rule)
    assert len(doc["results"]) == len(expected)
    violated = 0
    for r in doc["results"]:
        want = expected[r["ego"]].loc[r["frames"]].to_numpy()
        got = np.array(r["trace"], dtype=float)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
        assert r["satisfied"] == bool((want >= 0).all())
        violated += not r["satisfied"]
    assert doc["totals"][rule]["violated"] == violated


def test_input_columns_are_checked_against_the_input(capsys, highd, tmp_path):
    rules = tmp_path / "typo.stl"
    rules.write_text('rule T "t" (x):\n    G(thw_ > 1 s)\n')
    code, _, err = run(capsys, "check", highd, "--rules", rules)
    assert code == 2
    assert "typo.stl:2:7: unknown signal 'thw_'; did you mean 'thw'?" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("text, message", [
    ('rule A "a" (x):\n    G(forall x: x.x - ego.x > 2 s)\n',
     "2:29: the sides of '>' have different units: x.x - ego.x is in m, 2 s in s"),
    ('rule A "a" (x):\n    G(y.vx > 0)\n', "2:7: variable 'y' is not bound here; bind it with forall or exists"),
    ('rule A "a" (x):\n    G(abz(speed) > 0)\n', "2:7: unknown function 'abz'; did you mean 'abs'?"),
    ('rule A "a" (x):\n    G(ego.spead > 0)\n', "2:7: unknown signal 'spead'; did you mean 'speed'?"),
    ('rule A "a" (x):\n    G(clip(speed, 0) > 0)\n', "2:7: clip takes 3 arguments, got 2"),
    ('rule A "a" (x):\n    G(speed > 3 furlong)\n', "2:17: unexpected 'furlong'"),
    ('rule A "a" (x):\n    G[0, 2 m](speed > 3)\n', "2:10: an interval bound is a time, got 2 m; use s or ms"),
    ('param v = 3 m\nrule A "a" (x):\n    G[0, v](speed > 3)\n', "3:5: param 'v' is in m, but an interval bound is a time"),
    ('rule A "a" (x):\n    G(speed + 1)\n', "2:7: 'speed + 1' is a number, not a formula"),
])
def test_malformed_rules_get_one_located_error(capsys, highd, tmp_path, text, message):
    rules = tmp_path / "bad.stl"
    rules.write_text(text)
    code, out, err = run(capsys, "check", highd, "--rules", rules)
    assert code == 2 and out == ""
    assert f"bad.stl:{message}" in err, err
    assert "Traceback" not in err and err.count("bad.stl:") == 1


def test_every_error_of_a_file_in_one_run_in_file_order(capsys, tmp_path):
    rules = tmp_path / "bad.stl"
    rules.write_text('def near(x) := abs(x.y - ego.y) < 1 m & x.sped > 0\n'
                     'rule A "a" (x):\n    G(forall x: near(x) -> x.vx > 2 s)\n'
                     'rule B "b" (x):\n    G(in_frnt_of(ego, ego) & q.x > 0)\n')
    code, _, err = run(capsys, "parse", rules)
    assert code == 2
    lines = [line for line in err.splitlines() if "bad.stl:" in line]
    assert [line.split("bad.stl:")[1].split(":")[0] for line in lines] == ["1", "3", "5", "5"]
    assert "unknown signal 'sped'" in lines[0] and "different units" in lines[1]
    assert "unknown predicate 'in_frnt_of'; did you mean 'in_front_of'?" in lines[2]
    assert "variable 'q' is not bound" in lines[3]
    assert "4 errors" in err


def test_several_rule_files_are_merged_and_the_default_rules_are_each_files(capsys, highd, own):
    rules = load_rules([builtin_rules_dir(), own], signals=["dhw"])
    assert rules.default_rules() == ["R_G1", "R_I6", "R_I2", "HEADWAY", "DHW", "CLOSING"]
    code, out, _ = run(capsys, "check", highd, "--rules", builtin_rules_dir(),
                       "--rules", own, "--format", "csv", "--ego", "5")
    table = pd.read_csv(pd.io.common.StringIO(out))
    assert list(table.columns) == list(COLUMNS)
    assert list(table["rule"]) == ["R_G1", "R_I6", "R_I2", "HEADWAY", "DHW", "CLOSING"]
    assert code == (1 if (table["verdict"] == "violated").any() else 0)


def test_report_carries_provenance_and_units_convert(capsys, highd, own):
    code, out, _ = run(capsys, "check", highd, "--rules", own, "--rule", "CLOSING", "--format", "json",
                       "--param", "v_close=5")
    doc = json.loads(out)
    prov = doc["provenance"]
    assert doc["schema"] == "stlkit-check/1" and prov["finite"] == "weak"
    assert prov["params"]["t_h"] == 1.0 and prov["params"]["v_close"] == 5.0  # overrides are SI
    assert prov["rules"]["CLOSING"] == {"title": "Close in on no one ahead by more than 10 km/h", "law": "example",
                                        "robustness": "raw"}
    (f,) = prov["rule_files"]
    import hashlib

    assert f["sha256"] == hashlib.sha256(own.read_bytes()).hexdigest()
    assert load_rules(own, signals=["dhw"]).param_values()["v_close"] == 10 / 3.6


def test_a_violation_by_a_hair_keeps_its_sign(capsys, tmp_path):
    t = np.arange(3) * 0.1
    x_low = 0.3 - 1e-16  # 0.29999999999999993: violates x >= 0.3 by 5.6e-17
    sc = scenario_of({1: {"x": x_low + 0 * t, "y": 1.75, "vx": 0.0}}, 0.1)
    path = tmp_path / "hair.csv"
    write_plain(sc, path)
    rules = tmp_path / "hair.stl"
    rules.write_text('rule HAIR "x" (x):\n    G(x >= 0.3 m)\n')
    code, out, _ = run(capsys, "check", path, "--rules", rules, "--format", "json", "--trace")
    (r,) = json.loads(out)["results"]
    assert code == 1 and r["verdict"] == "violated"
    assert r["robustness"] < 0 and all(v < 0 for v in r["trace"])


def test_an_obligation_cut_off_by_the_end_is_inconclusive_when_weak(capsys, tmp_path):
    # Vehicle 1 slows below 5 m/s in its last second, vehicle 2 for two seconds without stopping.
    t = np.arange(50) * 0.1
    slow_at_end = np.where(t >= 4.0, 4.0, 20.0)
    slow_early = np.where((t >= 1.0) & (t < 3.0), 4.0, 20.0)
    sc = scenario_of({1: {"x": 20 * t, "y": 1.75, "vx": slow_at_end},
                      2: {"x": 200 + 20 * t, "y": 8.75, "vx": slow_early}}, 0.1)
    path = tmp_path / "stops.csv"
    write_plain(sc, path)
    rules = tmp_path / "stop.stl"
    rules.write_text('rule STOP "Who is slow stops within 2 s" (x):\n    G(speed < 5 m/s -> F[0, 2 s] speed < 1 m/s)\n')
    verdicts = {}
    for finite in ("weak", "strong"):
        code, out, _ = run(capsys, "check", path, "--rules", rules, "--format", "json", "--finite", finite)
        verdicts[finite] = ({r["ego"]: r["verdict"] for r in json.loads(out)["results"]}, code)
    assert verdicts["weak"] == ({1: "inconclusive", 2: "violated"}, 1)
    assert verdicts["strong"] == ({1: "violated", 2: "violated"}, 1)


def test_results_convert_to_a_data_frame():
    t = np.arange(20) * 0.1
    sc = scenario_of({1: {"x": 20 * t, "y": 1.75, "vx": 20.0}, 2: {"x": 5.5 + 22 * t, "y": 1.75, "vx": 22.0}}, 0.1)
    verdicts = check(sc, load_rules(), explain=True)
    frame = results_frame(verdicts)
    assert list(frame.columns) == list(COLUMNS) and len(frame) == 2 * 3
    bad = frame[frame["verdict"] == "violated"]
    assert list(bad[["ego", "rule", "culprit_vehicle"]].itertuples(index=False, name=None)) == [(1, "R_G1", 2)]


def test_tracks_meta_columns_are_signals_constant_over_a_vehicle(capsys, highd, tmp_path):
    rules = tmp_path / "meta.stl"
    rules.write_text('rule LC "At most one lane change" (example):\n    G(numLaneChanges <= 1)\n')
    code, out, _ = run(capsys, "check", highd, "--rules", rules, "--format", "json", "--trace")
    meta = pd.read_csv(highd.with_name("01_tracksMeta.csv")).set_index("id")
    results = json.loads(out)["results"]
    assert len(results) == len(meta)
    for r in results:
        assert set(r["trace"]) == {1.0 - meta.loc[r["ego"], "numLaneChanges"]}
        assert r["satisfied"] == (meta.loc[r["ego"], "numLaneChanges"] <= 1)
    assert code == (1 if (meta["numLaneChanges"] > 1).any() else 0)


@pytest.mark.slow  # end to end
def test_reports_follow_the_shipped_json_schema(capsys, highd, own, tmp_path):
    import jsonschema

    from stlkit.traffic.report import schema_path

    schema = json.loads(schema_path().read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    code, out, _ = run(capsys, "check", highd, "--rules", own, "--format", "json", "--trace", "--explain")
    jsonschema.validate(json.loads(out), schema)
    folder = tmp_path / "two"
    folder.mkdir()
    for name in ("01_tracks.csv", "01_tracksMeta.csv", "01_recordingMeta.csv"):
        (folder / name).write_bytes((highd.parent / name).read_bytes())
        (folder / name.replace("01", "02")).write_bytes((highd.parent / name).read_bytes())
    code, out, _ = run(capsys, "check", folder, "--format", "json", "--explain")
    doc = json.loads(out)
    jsonschema.validate(doc, schema)
    assert len(doc["recordings"]) == 2
    assert doc["totals"]["R_G1"]["checked"] == sum(r["totals"]["R_G1"]["checked"] for r in doc["recordings"])
