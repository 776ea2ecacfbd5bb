"""`stlkit check` end to end on a plain trajectory file: output, exit status, bad input."""

import json

import numpy as np
import pytest

from stlkit.cli import main
from stlkit.testing import scenario_of
from stlkit.traffic.plaincsv import write_plain


@pytest.fixture
def recording(tmp_path):
    t = np.arange(40) * 0.1
    sc = scenario_of({1: {"x": 20 * t, "y": 1.75, "vx": 20.0},       # tailgates vehicle 2
                      2: {"x": 5.5 + 22 * t, "y": 1.75, "vx": 22.0},
                      3: {"x": 60 + 20 * t, "y": 5.25, "vx": 20.0}}, 0.1)
    path = tmp_path / "scene.csv"
    write_plain(sc, path)
    return path


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_table_lists_the_violation_and_exits_1(capsys, recording):
    code, out, err = run(capsys, "check", recording, "--explain")
    assert code == 1, err
    assert "R_G1            1      0      3" in out
    assert "vehicle 2: keeps_safe_distance_prec(ego, x) decided; in_same_lane(ego, x) = +0.1325" in out


def test_json_carries_verdicts_traces_and_culprits(capsys, recording):
    code, out, _ = run(capsys, "check", recording, "--format", "json", "--trace", "--explain", "--ego", "1",
                       "--rule", "R_G1")
    doc = json.loads(out)
    assert code == 1 and doc["dt"] == pytest.approx(0.1)
    (r,) = doc["results"]
    assert r["ego"] == 1 and r["rule"] == "R_G1" and not r["satisfied"]
    assert r["robustness"] == pytest.approx(-0.01)
    assert r["first_violation_frame"] == 0 and r["first_violation_s"] == 0.0
    assert len(r["frames"]) == len(r["trace"]) == 40
    assert r["culprit"]["vehicle"] == 2


def test_satisfied_rules_exit_0(capsys, recording):
    code, out, _ = run(capsys, "check", recording, "--rule", "R_I6", "--format", "json")
    assert code == 0 and all(r["satisfied"] for r in json.loads(out)["results"])


def test_no_overtaking_zone_and_params_take_effect(capsys, recording):
    # Vehicle 3 drives in lane 1 through a zone that starts 50 m before a sign at x = 100.
    code, out, _ = run(capsys, "check", recording, "--rule", "R_I6", "--no-overtaking", "100", "--format", "json")
    bad = [r["ego"] for r in json.loads(out)["results"] if not r["satisfied"]]
    assert code == 1 and bad == [3]
    code, out, _ = run(capsys, "check", recording, "--rule", "R_I6", "--no-overtaking", "100",
                       "--param", "detection_range=0", "--ego", "3", "--format", "json")
    (r,) = json.loads(out)["results"]
    assert r["first_violation_frame"] > 0  # the zone now starts at the sign itself


def test_plot_writes_a_png(capsys, recording, tmp_path):
    png = tmp_path / "rho.png"
    code, _, err = run(capsys, "check", recording, "--ego", "1", "--plot", png)
    assert code == 1, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("extra, message", [
    (["--rule", "R_G9"], "unknown rule 'R_G9' (the rules are R_G1, R_I2, R_I6, R_G2, R_G3, R_G4, R_I1, R_I3, R_I4, R_I5); did you mean"),
    (["--ego", "77"], "unknown ego id 77"),
    (["--param", "t_c"], "--param 't_c': expected NAME=VALUE"),
    (["--param", "t_c=soon"], "'soon' is not a finite number"),
    (["--param", "t_k=2"], "unknown param 't_k'"),
    (["--no-overtaking", "5000"], "x = 5000 m lies outside the road section"),
    (["--no-overtaking", "300:200"], "the end X1 must lie after the sign X0"),
    (["--jobs", "0"], "--jobs must be at least 1"),
])
def test_bad_options_are_one_line_and_exit_2(capsys, recording, extra, message):
    code, out, err = run(capsys, "check", recording, *extra)
    assert code == 2 and out == ""
    assert message in err
    assert len(err.strip().splitlines()) == 1


def test_malformed_file_is_one_line_and_exit_2(capsys, recording, tmp_path):
    text = recording.read_text().splitlines()
    header, first = text[0].split(","), text[1].split(",")
    first[header.index("x")] = "abc"
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([text[0], ",".join(first)] + text[2:]) + "\n")
    (tmp_path / "bad.road.json").write_text((tmp_path / "scene.road.json").read_text())
    code, out, err = run(capsys, "check", bad)
    assert code == 2
    assert "bad.csv" in err and "'x'" in err
    assert len(err.strip().splitlines()) == 1


def test_missing_file(capsys, tmp_path):
    code, _, err = run(capsys, "check", tmp_path / "nope_tracks.csv")
    assert code == 2 and "file not found" in err


def test_jobs_split_one_recording_by_ego_with_the_same_result(capsys, recording):
    code1, one, _ = run(capsys, "check", recording, "--format", "json", "--explain")
    code2, two, _ = run(capsys, "check", recording, "--format", "json", "--explain", "--jobs", "2")
    assert code1 == code2 == 1
    assert json.loads(one) == json.loads(two)


def test_a_folder_is_checked_as_a_whole(capsys, recording, tmp_path):
    code, out, _ = run(capsys, "check", tmp_path, "--format", "json", "--rule", "R_G1", "--jobs", "2")
    doc = json.loads(out)
    assert code == 1 and len(doc["results"]) == 3 and doc["source"].endswith("scene.csv")


@pytest.mark.parametrize("value", ["0", "-1", "one"])
def test_a_direction_is_a_positive_number(capsys, recording, value):
    with pytest.raises(SystemExit) as info:
        run(capsys, "check", recording, "--direction", value)
    assert info.value.code == 2
    assert f"--direction: expected a direction number 1, 2, ..., got '{value}'" in capsys.readouterr().err
