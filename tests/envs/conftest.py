"""Shared set-up of the environment tests: quiet highway-env and gymnasium warnings, small envs."""

import warnings

import pytest

gymnasium = pytest.importorskip("gymnasium")


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def highway(name: str = "highway-fast-v0", **config):
    """A highway-env environment (skips the test without highway-env)."""
    pytest.importorskip("highway_env")
    import highway_env  # noqa: F401  registers the environments

    return gymnasium.make(name, config=config or None)
