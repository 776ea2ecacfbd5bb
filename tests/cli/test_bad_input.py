"""Nothing lost, nothing silently wrong: refusals that keep earlier outputs, and bounds on input."""

from pathlib import Path

import pytest

from stlkit.cli import main
from stlkit.traffic.files import replacing
from tests.recordings import SHORT_WARM_UP

SIGNALS = Path(__file__).resolve().parents[2] / "examples" / "signals.csv"
QUICK = ("--warm-up", str(SHORT_WARM_UP))  # of `stlkit generate`, where any traffic will do


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_generate_refuses_to_replace_recordings_without_force(capsys, tmp_path):
    assert run(capsys, "generate", tmp_path, "--duration", "5", "--quiet", *QUICK)[0] == 0
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    code, _, err = run(capsys, "generate", tmp_path, "--duration", "6", "--seed", "1", "--quiet", *QUICK)
    assert code == 2 and "already holds 01_tracks.csv" in err and "--force" in err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert run(capsys, "generate", tmp_path, "--duration", "6", "--seed", "1", "--quiet", "--force", *QUICK)[0] == 0
    assert (tmp_path / "01_tracks.csv").read_bytes() != before["01_tracks.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(before)  # no temporary file left


def test_a_write_that_fails_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "out.csv"
    path.write_text("old\n")
    with pytest.raises(RuntimeError):
        with replacing(path) as tmp:
            tmp.write_text("half of the new")
            raise RuntimeError("killed while writing")
    assert path.read_text() == "old\n" and list(tmp_path.iterdir()) == [path]
    with replacing(path) as tmp:
        assert tmp.suffix == ".csv" and tmp.parent == path.parent
        tmp.write_text("new\n")
    assert path.read_text() == "new\n" and list(tmp_path.iterdir()) == [path]


def test_jobs_are_capped_at_the_cores_and_top_must_not_be_negative(capsys, tmp_path):
    run(capsys, "generate", tmp_path, "--duration", "4", "--quiet", *QUICK)
    code, out, err = run(capsys, "check", tmp_path, "--jobs", "1000", "--quiet")
    assert code in (0, 1) and "--jobs 1000: using the" in err and "vehicles checked" in out
    code, _, err = run(capsys, "check", tmp_path, "--top", "-1")
    assert code == 2 and "--top must be a number of violations, 0 or more, got -1" in err


def test_rule_files_with_a_byte_order_mark_are_read(capsys, tmp_path):
    path = tmp_path / "bom.stl"
    path.write_bytes(b"\xef\xbb\xbf" + 'rule A "a" (x):\n    G(speed < 30)\n'.encode())
    code, out, _ = run(capsys, "parse", path)
    assert code == 0 and out.startswith('rule A "a" (x):')


def test_what_is_not_a_rule_file_is_refused_before_reading_it(capsys, tmp_path):
    big = tmp_path / "big.stl"
    with open(big, "wb") as f:
        f.truncate(9 * 2**20)
    code, _, err = run(capsys, "parse", big)
    assert code == 2 and "big.stl: a rule file holds at most 8 MiB of text" in err
    code, _, err = run(capsys, "parse", "/dev/zero")
    assert code == 2 and "/dev/zero: not a rule file" in err and "Traceback" not in err


def test_a_file_that_is_not_utf8_text_is_a_located_error(capsys, tmp_path):
    path = tmp_path / "gz.csv"
    path.write_bytes(b"\x1f\x8b\x08\x00\xff\xfe binary")
    (tmp_path / "gz.road.json").write_text('{"dt": 0.1, "lane_bounds": [0, 3.5], "x_range": [0, 100]}')
    code, _, err = run(capsys, "check", path)
    assert code == 2 and "gz.csv: not UTF-8 text (byte 0x8b at offset 1); expected a CSV file" in err
    assert "Traceback" not in err


def test_params_and_numbers_must_be_finite(capsys, tmp_path):
    run(capsys, "generate", tmp_path, "--duration", "4", "--quiet", *QUICK)
    for value in ("nan", "inf", "1e999"):
        code, _, err = run(capsys, "check", tmp_path, "--param", f"t_c={value}")
        assert code == 2 and f"--param 't_c={value}': '{value}' is not a finite number" in err
    rules = tmp_path / "huge.stl"
    rules.write_text('rule A "a" (x):\n    G(1e999 > speed)\n')
    code, _, err = run(capsys, "check", tmp_path, "--rules", rules)
    assert code == 2 and "huge.stl:2:7: the number 1e999 is too large to be represented" in err


@pytest.fixture
def two_cars(tmp_path):
    import numpy as np

    from stlkit.testing import scenario_of
    from stlkit.traffic.plaincsv import write_plain

    t = np.arange(3) * 0.1
    path = tmp_path / "ids.csv"
    write_plain(scenario_of({1: {"x": 20 * t, "y": 1.75, "vx": 20.0}, 2: {"x": 50 + 20 * t, "y": 1.75, "vx": 20.0}},
                            0.1), path)
    return path


def _with_id(path, new_id: str):
    lines = path.read_text().split("\n")
    lines = [line.replace(",2,", f",{new_id},", 1) if line.split(",")[1:2] == ["2"] else line for line in lines]
    path.write_text("\n".join(lines))


def test_ids_beyond_2_to_the_53_are_read_exactly(capsys, two_cars):
    _with_id(two_cars, "9007199254740993")  # 2^53 + 1: a float64 would read 2^53
    code, out, _ = run(capsys, "check", two_cars, "--format", "csv")
    assert {line.split(",")[2] for line in out.splitlines()[1:]} == {"1", "9007199254740993"}


@pytest.mark.parametrize("token, message", [
    ("99999999999999999999999", "row 5 (frame 0): column 'id': 99999999999999999999999 lies outside the 64-bit range"),
    ("1_000", "row 5 (frame 0, id 1_000): column 'id': expected a whole number, got '1_000'"),
])
def test_ids_that_are_no_int64_are_located_errors(capsys, two_cars, token, message):
    _with_id(two_cars, token)
    code, _, err = run(capsys, "check", two_cars)
    assert code == 2 and "ids.csv: " + message in err


def _corpus(tmp_path, plain):
    """(argv, what the one-line error must say) for broken inputs of every kind."""
    road = '{"dt": 0.1, "lane_bounds": [0, 3.5], "x_range": [0, 100]%s}'
    files = {}

    def recording(name, csv: bytes, sidecar: str):
        (tmp_path / f"{name}.csv").write_bytes(csv)
        (tmp_path / f"{name}.road.json").write_text(sidecar)
        files[name] = tmp_path / f"{name}.csv"

    good = plain.read_bytes()
    recording("binary", b"\xff\xfe\x00 not text", road % "")
    recording("deep", good, road % (', "source": ' + "[" * 100000 + "]" * 100000))
    recording("meta5", good, road % ', "source": {"recording_meta": 5}')
    recording("dt0", good, '{"dt": 1e400, "lane_bounds": [0, 3.5], "x_range": [0, 100]}')
    rules = {"nested": 'rule A "a" (x):\n    G(' + "!" * 30000 + "(speed > 0))\n",
             "chain": 'rule A "a" (x):\n    G(' + " & ".join(f"speed > {i}" for i in range(30000)) + ")\n"}
    for name, text in rules.items():
        (tmp_path / f"{name}.stl").write_text(text)
    (tmp_path / "afile").write_text("")
    return [
        (["check", files["binary"]], "binary.csv: not UTF-8 text"),
        (["check", files["deep"]], "deep.road.json: the JSON nests too deeply"),
        (["check", files["meta5"]], "meta5.road.json: key 'source', 'recording_meta': expected an object"),
        (["check", files["dt0"]], "dt0.road.json: key 'dt': expected a positive number"),
        (["check", plain, "--rules", tmp_path / "nested.stl"], "nested.stl:1:1: the text nests too deeply"),
        (["check", plain, "--rules", tmp_path / "chain.stl"], "chain.stl:1:1: the text nests too deeply"),
        (["check", plain, "--plot", tmp_path / "out.xyz"], "--plot"),
        (["check", plain, "--plot", tmp_path / "missing" / "out.png"], "does not exist"),
        (["check", plain, "--rule", "R_G9"], "unknown rule 'R_G9'"),
        (["check", plain, "--plugin", tmp_path / "nope.py"], "nope.py"),
        (["check", tmp_path / "nope.csv"], "nope.csv"),
        (["parse", "/dev/zero"], "/dev/zero: not a rule file"),
        (["eval", "speed > 0", SIGNALS, "--out", tmp_path / "missing" / "x.csv"], "does not exist"),
        (["generate", tmp_path / "afile" / "sub", "--duration", "2"], "cannot make the folder"),
    ]


@pytest.mark.slow  # end to end
def test_every_broken_input_is_one_located_line_and_leaves_outputs_alone(capsys, tmp_path, two_cars):
    out = tmp_path / "outputs"
    out.mkdir()
    (out / "kept.csv").write_text("earlier output\n")
    for argv, message in _corpus(out, two_cars):
        code, stdout, err = run(capsys, *argv)
        assert code == 2, (argv, err)
        assert err.startswith(f"stlkit {argv[0]}: error: ") and message in err.splitlines()[0], (argv, err)
        assert "Traceback" not in err and stdout == "", (argv, err)
    assert (out / "kept.csv").read_text() == "earlier output\n"
    assert not list(out.glob(".*.tmp*"))
