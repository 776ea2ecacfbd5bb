"""`stlkit check --scheduler`: a local Dask cluster, started in this process, gives the report of
`--jobs 1`."""

from __future__ import annotations

import json

import pytest

from stlkit.cli import main
from stlkit.traffic.generator import GeneratorConfig
from stlkit.traffic.highd import write_recording
from tests.recordings import SHORT_WARM_UP, generated

distributed = pytest.importorskip("dask.distributed")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("recordings")
    for n in (1, 2):
        write_recording(generated(GeneratorConfig(duration=8.0, seed=n, warm_up=SHORT_WARM_UP), n), out / f"0{n}_tracks.csv")
    return out


def report(capsys, *argv) -> dict:
    capsys.readouterr()
    assert main(["check", *map(str, argv), "--format", "json", "--quiet"]) in (0, 1)
    doc = json.loads(capsys.readouterr().out)
    doc.pop("provenance")
    return doc


@pytest.mark.slow  # end to end
@pytest.mark.parametrize("threads", [1, 3])  # 3 threads and 2 recordings: each split by ego
def test_a_local_cluster_gives_the_report_of_one_process(folder, capsys, threads):
    with distributed.LocalCluster(n_workers=1, threads_per_worker=threads, processes=False,
                                  dashboard_address=None) as cluster:
        on_cluster = report(capsys, folder, "--scheduler", cluster.scheduler_address)
    assert on_cluster == report(capsys, folder, "--jobs", "1")
    assert on_cluster["totals"]["R_G1"]["checked"] > 0


def test_an_unreachable_scheduler_is_a_clear_error(tmp_path, capsys, monkeypatch):
    from stlkit.traffic import cluster

    folder = tmp_path
    write_recording(generated(GeneratorConfig(duration=1.0, seed=1, warm_up=SHORT_WARM_UP), 1), folder / "01_tracks.csv")

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 0.5)
    assert main(["check", str(folder), "--scheduler", "tcp://127.0.0.1:9", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--scheduler tcp://127.0.0.1:9: cannot reach a Dask scheduler there" in err and "Traceback" not in err
