"""A vehicle's footprint is the same box wherever the traffic goes: the generator's rotated
rectangles are written as the boxes a drone records, highD's recorded boxes are read as they are,
and the plain CSV carries them on."""

from __future__ import annotations

import numpy as np
import pytest

from stlkit.errors import DataError
from stlkit.traffic.generator import GeneratorConfig
from stlkit.traffic.highd import read_recording, write_recording
from stlkit.traffic.plaincsv import read_plain, write_plain
from stlkit.traffic.traces import ego_trace
from stlkit.traffic.world import Scenario, Traffic
from tests.recordings import SHORT_WARM_UP
from tests.recordings import generated as generated_recording

# A minute of traffic with many cut-ins: lane changes, hence headings away from 0.
CONFIG = GeneratorConfig(duration=30.0, seed=4, cut_ins=0.8, density=20.0, warm_up=SHORT_WARM_UP)


@pytest.fixture(scope="module")
def generated() -> list[Scenario]:
    return generated_recording(CONFIG)


@pytest.fixture(scope="module")
def written(generated, tmp_path_factory) -> list[Scenario]:
    path = tmp_path_factory.mktemp("boxes") / "01_tracks.csv"
    write_recording(generated, path)
    return read_recording(path)


def drone_box(t: Traffic) -> np.ndarray:
    """(R, 2) [m] the box around each row's length × width rectangle at its heading, by hand."""
    k = t.row_vehicle
    c, s = np.abs(np.cos(t.heading)), np.abs(np.sin(t.heading))
    return np.stack([t.length[k] * c + t.width[k] * s, t.length[k] * s + t.width[k] * c], axis=1)


def test_the_generator_writes_the_box_of_the_rotated_rectangle(generated, written):
    for g, w in zip(generated, written):
        turning = np.abs(g.traffic.heading) > 0.02  # rows of a lane change
        assert turning.sum() > 50
        np.testing.assert_allclose(w.traffic.box, drone_box(g.traffic), rtol=0, atol=0.005 + 1e-9)
        assert (w.traffic.box[turning, 1] > g.traffic.width[g.traffic.row_vehicle][turning] + 0.05).any()
        # tracksMeta keeps the vehicle's own size
        np.testing.assert_allclose(w.traffic.length, g.traffic.length, atol=0.005 + 1e-9)
        np.testing.assert_allclose(w.traffic.width, g.traffic.width, atol=0.005 + 1e-9)


def test_a_rule_sees_the_same_footprint_in_the_file_as_in_the_simulation(generated, written):
    """The lateral extent hy a rule reads from the written file is the simulated vehicle's."""
    g, w = generated[1], written[1]
    k = int(np.argmax(np.bincount(g.traffic.row_vehicle, weights=np.abs(g.traffic.heading))))  # most turning
    sim, rec = ego_trace(g, k).trace, ego_trace(w, k).trace
    for name in ("hx", "hy"):
        a, b = sim.signals[name], rec.signals[name]
        np.testing.assert_allclose(b, a, rtol=0, atol=0.003 + 1e-9)
    assert np.nanmax(rec.signals["hy"]) > 0.5 * g.traffic.width[k] + 0.05


def test_recorded_boxes_survive_highd_and_the_plain_format(written, tmp_path):
    d2 = written[1]
    write_recording(written, tmp_path / "again" / "01_tracks.csv")
    again = read_recording(tmp_path / "again" / "01_tracks.csv")
    np.testing.assert_array_equal(again[1].traffic.box, d2.traffic.box)
    write_plain(d2, tmp_path / "d2.csv")
    plain = read_plain(tmp_path / "d2.csv")
    np.testing.assert_array_equal(plain.traffic.box, d2.traffic.box)
    assert "box_length" not in plain.traffic.columns
    write_recording([plain], tmp_path / "third" / "01_tracks.csv")
    third = read_recording(tmp_path / "third" / "01_tracks.csv")
    np.testing.assert_allclose(third[0].traffic.x, d2.traffic.x, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(third[0].traffic.box, d2.traffic.box)


def test_a_plain_file_without_boxes_rotates_its_rectangles(generated, tmp_path):
    write_plain(generated[1], tmp_path / "g.csv")
    assert "box_length" not in (tmp_path / "g.csv").read_text().splitlines()[0]
    assert read_plain(tmp_path / "g.csv").traffic.box is None


def _with_box_columns(tmp_path, header_edit, cell_edit=None):
    s = generated_recording(GeneratorConfig(duration=5.0, seed=1, warm_up=SHORT_WARM_UP))[1]
    s = Scenario(s.road, Traffic(**{**s.traffic.__dict__, "box": drone_box(s.traffic)}), s.source)
    write_plain(s, tmp_path / "b.csv")
    lines = (tmp_path / "b.csv").read_text().splitlines()
    lines = header_edit(lines)
    if cell_edit:
        lines = cell_edit(lines)
    (tmp_path / "b.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError) as info:
        read_plain(tmp_path / "b.csv")
    return str(info.value)


def test_a_box_needs_both_sizes(tmp_path):
    def drop_last_column(lines):
        return [line.rsplit(",", 1)[0] for line in lines]
    assert "column 'box_length' needs 'box_width' beside it" in _with_box_columns(tmp_path, drop_last_column)


def test_a_box_size_must_be_positive(tmp_path):
    def zero_in_row_3(lines):
        lines[2] = lines[2].rsplit(",", 1)[0] + ",0"
        return lines
    message = _with_box_columns(tmp_path, lambda lines: lines, zero_in_row_3)
    assert "row 3" in message and "column 'box_width': expected a positive box size [m]" in message
