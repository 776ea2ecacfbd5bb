"""`stlkit parse` and `stlkit eval`: output, exit status, and one-line errors on bad input."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stlkit.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_parse_prints_the_normalised_rules(capsys):
    code, out, err = run(capsys, "parse", "--core", str(EXAMPLES / "speed.stl"))
    assert code == 0, err
    assert 'rule SPEED "Keep to the speed limit" (StVO §3(3)):\n    G(speed <= v_max)' in out
    assert "rulebook example: GAP > SPEED" in out


def test_parse_reports_a_syntax_error_and_exits_2(capsys, tmp_path):
    bad = tmp_path / "bad.stl"
    bad.write_text('rule R "t" (l):\n    G[0, 3] (speed < 30 && gap > 2)\n')
    code, out, err = run(capsys, "parse", "--core", str(bad))
    assert code == 2 and out == ""
    assert f"{bad}:2:26: unexpected '&'" in err
    assert err.rstrip().endswith("^")


def test_eval_prints_robustness(capsys, tmp_path):
    csv = tmp_path / "s.csv"
    pd.DataFrame({"speed": [10.0, 20, 35, 25]}).to_csv(csv, index=False)
    out_csv = tmp_path / "rho.csv"
    code, out, err = run(capsys, "eval", "G[0, 0.1](speed < 30)", str(csv), "--dt", "0.1", "--out", str(out_csv))
    assert code == 0, err
    np.testing.assert_allclose(pd.read_csv(out_csv)["robustness"], [10, -5, -5, 5])


def test_eval_uses_params_and_defs_of_a_rule_file(capsys):
    code, out, err = run(capsys, "eval", "G(too_close() -> speed <= v_max)", str(EXAMPLES / "signals.csv"),
                         "--dt", "0.1", "--rules", str(EXAMPLES / "speed.stl"))
    assert code == 0, err
    assert "robustness" in out


@pytest.mark.parametrize("argv, message", [
    (["eval", "G(sped < 3)", "SIGNALS", "--dt", "0.1"], "unknown signal 'sped'; did you mean 'speed'?"),
    (["eval", "G(speed < 3", "SIGNALS", "--dt", "0.1"], "the text ends too early"),
    (["eval", "G[0, 0.15](speed < 3)", "SIGNALS", "--dt", "0.1"], "not a whole multiple of dt"),
    (["eval", "G(speed < 3)", "SIGNALS", "--dt", "-1"], "--dt must be a positive number"),
    (["eval", "G(speed < 3)", "missing.csv", "--dt", "0.1"], "missing.csv: file not found"),
    (["eval", "G(speed < 3)", "BAD", "--dt", "0.1"], "row 3: column 'speed': expected a number, got 'fast'"),
    (["parse", "nowhere.stl"], "rule file not found"),
])
def test_bad_input_is_one_error_and_exit_2(capsys, tmp_path, argv, message):
    good, bad = tmp_path / "good.csv", tmp_path / "bad.csv"
    good.write_text("speed\n1\n2\n")
    bad.write_text("speed\n1\nfast\n")
    argv = [str(good) if a == "SIGNALS" else str(bad) if a == "BAD" else a for a in argv]
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert message in err
    assert "Traceback" not in err


def test_help_imports_no_torch_or_matplotlib():
    # What keeps `stlkit --help` quick: neither the package nor the help pulls in torch or matplotlib.
    code = ("import sys\nfrom stlkit.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print('heavy:', 'torch' in sys.modules, 'matplotlib' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert "parse" in proc.stdout and "eval" in proc.stdout
    assert proc.stdout.strip().splitlines()[-1] == "heavy: False False", proc.stdout + proc.stderr
    probe = subprocess.run([sys.executable, "-c", "import stlkit, sys; print('torch' in sys.modules, "
                            "'matplotlib' in sys.modules)"], capture_output=True, text=True)
    assert probe.stdout.strip() == "False False"


def test_parse_checks_rules_against_plugins_and_the_inputs_columns(capsys, tmp_path):
    ttc = str(EXAMPLES / "ttc.stl")
    assert main(["parse", ttc]) == 2 and "unknown predicate 'ttc_at_least'" in capsys.readouterr().err
    assert main(["parse", ttc, "--plugin", str(EXAMPLES / "ttc_plugin.py")]) == 0
    assert "ttc_at_least(ego, x, 3 s)" in capsys.readouterr().out
    rules = tmp_path / "dhw.stl"
    rules.write_text('rule D "d" (x):\n    G(dhw > 10 m)\n')
    assert main(["parse", str(rules)]) == 2 and "unknown signal 'dhw'" in capsys.readouterr().err
    assert main(["parse", str(rules), "--signal", "dhw"]) == 0


def test_a_command_whose_extra_is_missing_names_it():
    from types import SimpleNamespace

    from stlkit.cli import _missing

    module = SimpleNamespace(EXTRA="learning", REQUIRES=("json", "no_such_module_here"))
    assert _missing(module) == ("this command needs no_such_module_here, which is not installed: "
                                "pip install 'stlkit[learning]'")
    assert _missing(SimpleNamespace(EXTRA="planner", REQUIRES=("json",))) is None
