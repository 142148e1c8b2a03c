"""High-fidelity, piston-resolved simulator of a closed-loop hydrostatic transmission.

Public API: ``Params``, ``simulate``, ``Result``, ``SimulationError``, ``Profile``,
``Inputs``, ``Scenario`` and the scenario factories in ``highfid.scenarios``.
"""
from . import _numba_cache  # noqa: F401  (must precede every compiled module)
from .params import Params, ParamSpec, SPECS
from .profiles import Inputs, Profile
from .scenarios import Scenario
from .simulate import Result, SimulationError, SolverSettings, simulate
from .ctq import CTQ_NAMES, CTQ_UNITS, NEUTRAL_CTQS, NotSettledError, evaluate_ctqs

__all__ = ["Params", "ParamSpec", "SPECS", "Inputs", "Profile", "Scenario", "Result",
           "SimulationError", "SolverSettings", "simulate", "CTQ_NAMES", "CTQ_UNITS",
           "NEUTRAL_CTQS", "NotSettledError", "evaluate_ctqs"]
