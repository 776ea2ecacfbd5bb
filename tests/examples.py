"""How many examples a property draws: `ci`, the default profile, draws the full count; `dev`, the
profile of `make test-fast`, the same share of it as of the default 200 (30), at least one."""

import os

FULL, QUICK = 200, 30  # examples of a property without a count of its own, per profile
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")


def examples(n: int) -> int:
    """The examples of a property that draws n in the full run."""
    return n if PROFILE != "dev" else max(1, round(n * QUICK / FULL))
