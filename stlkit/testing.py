"""Hypothesis strategies for property-testing formulas and the rules written with them.

    from hypothesis import given
    from stlkit.testing import formulas, traces

    @given(formulas(["speed", "gap"], dt=0.1), traces(["speed", "gap"]))
    def test_my_identity(phi, trace): ...

The strategies of the language (`stlkit.lang.strategies`: formulas, expressions, traces) and of the
traffic world (`stlkit.traffic.strategies`: scenarios) in one place. Needs hypothesis
(`pip install 'stlkit[testing]'`).
"""

from stlkit.lang.strategies import (
                                    FUNCTIONS,
                                    UNITS,
                                    atoms,
                                    expressions,
                                    formulas,
                                    intervals,
                                    numbers,
                                    signal_arrays,
                                    traces,
                                    vehicle_traces,
)
from stlkit.traffic.strategies import scenario_of, scenarios

__all__ = ["FUNCTIONS", "UNITS", "numbers", "expressions", "atoms", "intervals", "formulas", "signal_arrays",
           "traces", "vehicle_traces", "scenario_of", "scenarios"]
