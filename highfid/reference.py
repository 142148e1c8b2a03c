"""The same equations through ``scipy.integrate.solve_ivp``: the stiff reference solver.

``circuit.evaluate`` (right-hand side and analytic Jacobian, compiled) is wrapped for
``solve_ivp`` so that Radau, BDF and LSODA solve exactly the model ``simulate`` does.
Used by the tests (agreement of the compiled BDF2 integrator with Radau at rtol 1e-8)
and by ``benchmarks/hifi_speed.py``.
"""
from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from . import circuit as C
from . import layout as L
from .pack import pack
from .integrator import inputs_at
from .params import Params
from .simulate import initial_state


def reference_states(prm: Params, scenario, method: str = "Radau", rtol: float = 1e-8,
                     atol: np.ndarray | None = None, t_end: float | None = None,
                     t_out: np.ndarray | None = None):
    """Integrate ``scenario`` with ``solve_ivp``; returns (t_out, states, info dict).

    atol defaults to 1 Pa on pressures and 1e-10 (SI) on the mechanical states.

    Parameters
    ----------
    prm : Params
        The design.
    scenario : Scenario
        The run.
    method : str
        The ``solve_ivp`` method.
    rtol : float
        Relative tolerance.
    atol : numpy.ndarray, optional
        Per-state absolute tolerances (SI).
    t_end : float, optional
        End [s] (default the scenario's).
    t_out : numpy.ndarray, optional
        Output times [s] (default the scenario's).

    Returns
    -------
    t_out : numpy.ndarray
        The output times [s].
    states : numpy.ndarray
        The states there (SI).
    info : dict
        The solver's counters.
    """
    P = pack(prm)
    table = scenario.inputs.table()
    y0 = initial_state(prm, omega_m=scenario.initial_motor_speed_rpm * np.pi / 30.0,
                       alpha=scenario.initial_stroke * prm.pump_max_swash_angle,
                       side_dp=scenario.initial_side_dp)
    t_end = scenario.t_end if t_end is None else t_end
    if t_out is None:
        t_out = scenario.output_times()
        t_out = t_out[t_out <= t_end + 1e-12]
    if atol is None:
        atol = np.full(L.N_STATE, 1.0)
        atol[L.X:] = 1e-10
    u = np.zeros(L.N_INPUT)
    counts = {"nfev": 0, "njev": 0}

    def fun(t, y):
        inputs_at(table, t, u)
        counts["nfev"] += 1
        return C.rhs(y, u, P)

    def jac(t, y):
        inputs_at(table, t, u)
        counts["njev"] += 1
        return C.dense_jacobian(y, u, P)

    kw = dict(method=method, rtol=rtol, atol=atol, t_eval=t_out)
    if method in ("Radau", "BDF", "LSODA"):
        kw["jac"] = jac
    t0 = time.perf_counter()
    sol = solve_ivp(fun, (0.0, t_end), y0, **kw)
    wall = time.perf_counter() - t0
    if not sol.success:
        raise RuntimeError(f"solve_ivp({method}) failed: {sol.message}")
    return sol.t, sol.y.T, dict(wall_s=wall, nfev=counts["nfev"], njev=counts["njev"],
                                steps=int(sol.t.size), method=method)
