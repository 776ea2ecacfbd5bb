"""Generated recordings for the tests, simulated once per test run.

Many test modules drive, check or replay the same generated traffic, and the test processes
(pytest-xdist's workers) each hold their own module fixtures: a minute of dense traffic was
simulated eight times in one run. `generated` simulates a recording the first time a process of
the run asks for it and leaves it in the run's folder (`FOLDER`, made by conftest and removed at
the end of the run); later requests, from any process, read it back, and a process asking while
another simulates it waits for that one. Outside a test run it simply simulates. The tests of the
generator's properties and determinism call the generator itself.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from pathlib import Path

from stlkit.traffic.generator import GeneratorConfig, generate_recording
from stlkit.traffic.world import Scenario

__all__ = ["FOLDER", "SHORT_WARM_UP", "generated"]

#: The environment variable naming this run's folder of generated recordings.
FOLDER = "STLKIT_TEST_RECORDINGS"

#: [s] of warm-up for the traffic of tests that need some traffic, not steady traffic: a few
#: seconds of recording cost less than the minute of warm-up before them.
SHORT_WARM_UP = 10.0


def generated(config: GeneratorConfig, recording_id: int = 1) -> list[Scenario]:
    """`generate_recording(config, recording_id)`, simulated once per test run; every call gets
    its own copy, so that no test sees what another did to its scenarios."""
    folder = os.environ.get(FOLDER)
    if not folder:
        return generate_recording(config, recording_id)
    key = hashlib.sha256(repr((config, recording_id)).encode()).hexdigest()[:32]
    path = Path(folder) / f"{key}.pickle"
    with open(path.with_suffix(".lock"), "w") as lock:
        _hold(lock)  # a process asking for a recording another is simulating waits for it
        if path.exists():  # written whole by a process of this run (below), never by anyone else
            with open(path, "rb") as f:
                return pickle.load(f)
        scenarios = generate_recording(config, recording_id)
        part = path.with_name(f"{path.name}.{os.getpid()}")  # unique where there is no lock
        with open(part, "wb") as f:
            pickle.dump(scenarios, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(part, path)
    return scenarios


def _hold(lock) -> None:
    """Hold an exclusive lock on an open file until it is closed (where the system has flock)."""
    try:
        import fcntl
    except ImportError:  # no flock: two processes may simulate the same recording, which is only slower
        return
    fcntl.flock(lock, fcntl.LOCK_EX)
