"""Test-wide settings: one thread for numpy/torch (two shared cores make more threads slower),
and hypothesis profiles: `ci` (the default) runs a few hundred examples per property."""

import os
import shutil
import tempfile

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import HealthCheck, settings  # noqa: E402

from tests.examples import FULL, PROFILE, QUICK  # noqa: E402
from tests.recordings import FOLDER  # noqa: E402

for name, count in (("ci", FULL), ("dev", QUICK)):
    settings.register_profile(name, max_examples=count, deadline=None,
                              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.load_profile(PROFILE)

_MADE: str | None = None  # the folder of generated recordings this process made


def pytest_configure(config):
    # One folder of generated recordings for the whole run, made before the worker processes start
    # (they inherit the variable) and removed by the process that made it.
    if not hasattr(config, "workerinput") and not os.environ.get(FOLDER):
        global _MADE
        os.environ[FOLDER] = _MADE = tempfile.mkdtemp(prefix="stlkit-recordings-")
    try:
        import torch
    except ImportError:
        return
    torch.set_num_threads(1)


def pytest_unconfigure(config):
    if _MADE:
        shutil.rmtree(_MADE, ignore_errors=True)
        os.environ.pop(FOLDER, None)
