"""Test-wide settings: one thread for numpy/torch (two shared cores make more threads slower),
and hypothesis profiles: `ci` (the default) runs a few hundred examples per property."""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import HealthCheck, settings  # noqa: E402

from tests.examples import FULL, PROFILE, QUICK  # noqa: E402

for name, count in (("ci", FULL), ("dev", QUICK)):
    settings.register_profile(name, max_examples=count, deadline=None,
                              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.load_profile(PROFILE)


def pytest_configure(config):
    try:
        import torch
    except ImportError:
        return
    torch.set_num_threads(1)
