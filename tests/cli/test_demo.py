"""`stlkit demo` end to end with one held-out episode per planner (about 20 s)."""

import pytest

from stlkit.cli import main


@pytest.mark.slow
def test_demo_checks_a_recording_compares_the_planners_and_draws(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    for section in ("== 1.", "== 2.", "== 3.", "== 4."):
        assert section in out
    assert "vehicles checked" in out and "violations, worst first" in out
    assert "baseline" in out and "learned" in out and "by the rule book" in out
    assert (tmp_path / "recording" / "01_tracks.csv").exists()
    for name in ("truck_and_sign.png", "heatmap_R_I6.png", "heatmap_R_G1.png", "heatmap_R_I2.png"):
        assert (tmp_path / name).stat().st_size > 1000


def test_demo_refuses_a_negative_episode_count(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--episodes", "-1"]) == 2
    assert "--episodes" in capsys.readouterr().err
