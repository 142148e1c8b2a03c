"""``simulate(params, scenario) -> Result``: run the high-fidelity model of one scenario.

The run is the compiled BDF2 integration of ``circuit.evaluate`` (``integrator``); the
result's signals are the states at the output times plus the flows, torque and moment
re-evaluated from them, converted to the units in the column names. The run's
``SolverSettings`` are ``solver_settings``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from . import circuit as C
from . import layout as L
from . import integrator as I
from .params import BAR, DEG, Params, RPM
from .solver_settings import SolverSettings


class SimulationError(RuntimeError):
    """A run that failed: a non-finite state or a step whose Newton iteration diverged.

    Parameters
    ----------
    message : str
        What failed.
    t : float, optional
        When [s].
    state : dict, optional
        The state there, by state name (SI).
    """

    def __init__(self, message, t=None, state=None):
        super().__init__(message)
        self.t = t
        self.state = state


@dataclass
class Result:
    """Outcome of one run: ``signals`` indexed by time [s], plus solver statistics.

    Attributes
    ----------
    signals : pandas.DataFrame
        The signals (``signals_from_states``), units in their names.
    params : Params
        The design.
    scenario : Scenario
        The scenario run.
    stats : dict
        Solver counters (steps, Newton iterations, rejected steps, realtime factor).
    wall_s : float
        Wall time [s].
    states : numpy.ndarray or None
        The states at the output times (SI).
    settings : SolverSettings or None
        The settings of the run's last part.
    """

    signals: pd.DataFrame
    params: Params
    scenario: object
    stats: dict = field(default_factory=dict)
    wall_s: float = 0.0
    states: np.ndarray | None = None
    settings: SolverSettings | None = None


def initial_state(prm: Params, omega_m: float = 0.0, alpha: float = 0.0,
                  side_dp: float = 0.0) -> np.ndarray:
    """Loop and chambers at charge pressure (the high side ``side_dp`` above), servo
    chambers at case, swash at ``alpha`` [rad], motor at ``omega_m`` [rad/s].

    Parameters
    ----------
    prm : Params
        The design.
    omega_m : float
        Motor speed [rad/s].
    alpha : float
        Swash angle [rad].
    side_dp : float
        p1 - p2 [Pa] at the start.

    Returns
    -------
    numpy.ndarray
        The state (``layout``), SI.
    """
    y = np.zeros(L.N_STATE)
    p_ch = prm.case_pressure + prm.charge_relief_pressure
    y[:L.N_CH] = p_ch
    y[L.P1] = y[L.P2] = y[L.PC] = p_ch
    y[L.P1 if side_dp > 0 else L.P2] += abs(side_dp)
    # each chamber starts at the pressure of the side its kidney joins (theta = 0):
    # pump kidney B (cos < 0) and motor kidney A (cos > 0) face side 1
    cos_i = np.cos(2.0 * np.pi * np.arange(L.Z) / L.Z)
    y[L.PP0:L.PP0 + L.Z] = np.where(cos_i < 0.0, y[L.P1], y[L.P2])
    y[L.PM0:L.PM0 + L.Z] = np.where(cos_i > 0.0, y[L.P1], y[L.P2])
    y[L.PS1] = y[L.PS2] = prm.case_pressure
    y[L.X] = alpha * prm.servo_arm
    y[L.WM] = omega_m
    y[L.WR] = omega_m
    return y


def run_states(prm: Params, table: np.ndarray, t_end: float, t_out: np.ndarray,
               y0: np.ndarray, settings: SolverSettings = SolverSettings(), t0: float = 0.0):
    """Integrate from ``y0`` at ``t0`` and return (states at t_out, stats dict); raise
    SimulationError on failure.

    Parameters
    ----------
    prm : Params
        The design.
    table : numpy.ndarray
        The input table (``Inputs.table``).
    t_end : float
        End [s].
    t_out : numpy.ndarray
        Output times [s].
    y0 : numpy.ndarray
        The state at ``t0``.
    settings : SolverSettings
        The settings.
    t0 : float
        Start [s].

    Returns
    -------
    states : numpy.ndarray
        The states at ``t_out``.
    stats : dict
        The solver counters.

    Raises
    ------
    SimulationError
        The integration failed (its time and state attached).
    """
    P = settings.packed(prm)
    y_out = np.zeros((t_out.size, L.N_STATE))
    stats = np.zeros(I.N_STATS)
    y_fail = np.zeros(L.N_STATE)
    I.integrate(np.asarray(y0, float), float(t0),
                float(t_end), P, table, t_out, settings.dt, settings.dt_min,
                settings.step_angle, settings.max_iter, settings.atol(), settings.rtol,
                settings.lte_atol(), settings.lte_rtol, y_out, stats, y_fail)
    st = dict(steps=int(stats[I.S_STEPS]), newton_iterations=int(stats[I.S_ITERS]),
              max_newton_iterations=int(stats[I.S_MAX_ITERS]),
              rejected_steps=int(stats[I.S_REJECTED]),
              error_rejected_steps=int(stats[I.S_LTE_REJECTED]))
    status = int(stats[I.S_STATUS])
    if status != I.STATUS_OK:
        t_fail = float(stats[I.S_T_FAIL])
        what = "Newton did not converge" if status == I.STATUS_NEWTON_FAILED else \
            "the state became non-finite"
        state = dict(zip(L.STATE_NAMES, y_fail.tolist()))
        worst = {k: state[k] for k in ("p1", "p2", "pc", "ps1", "ps2", "x", "wm")}
        raise SimulationError(f"simulation failed at t = {t_fail:.6f} s: {what} even at the "
                              f"smallest step; state {worst}", t=t_fail, state=state)
    return y_out, st


def signals_from_states(prm: Params, table: np.ndarray, t_out: np.ndarray,
                        y_out: np.ndarray, per_piston: bool = False,
                        settings: SolverSettings = SolverSettings()) -> pd.DataFrame:
    """Signals with units in their names, recomputed from the states at ``t_out``.

    Parameters
    ----------
    prm : Params
        The design.
    table : numpy.ndarray
        The input table.
    t_out : numpy.ndarray
        Output times [s].
    y_out : numpy.ndarray
        The states there.
    per_piston : bool
        Also every chamber pressure.
    settings : SolverSettings
        The settings (their smoothing).

    Returns
    -------
    pandas.DataFrame
        The signals indexed by time [s]: pressures in gauge bar, speeds in rpm, angles in
        rad or deg, torques in N m, flows in l/min, currents in A, as their names say.
    """
    P = settings.packed(prm)
    n = t_out.size
    aux = np.zeros((n, L.N_AUX))
    _aux_rows(y_out, t_out, table, P, aux)
    to_bar = lambda pa: (pa - prm.case_pressure) / BAR  # noqa: E731  gauge bar
    lpm = 60000.0
    d = {
        "p1_bar": to_bar(y_out[:, L.P1]),
        "p2_bar": to_bar(y_out[:, L.P2]),
        "pc_bar": to_bar(y_out[:, L.PC]),
        "ps1_bar": to_bar(y_out[:, L.PS1]),
        "ps2_bar": to_bar(y_out[:, L.PS2]),
        "alpha_deg": y_out[:, L.X] / prm.servo_arm / DEG,
        "omega_m_rpm": y_out[:, L.WM] / RPM,
        "omega_p_rpm": np.interp(t_out, table[0], table[4]) / RPM,
        "theta_m_rad": y_out[:, L.THM],
        "theta_p_rad": y_out[:, L.THP],
        "motor_torque_nm": aux[:, L.A_TORQUE],
        "friction_torque_nm": aux[:, L.A_TFRIC],
        "load_torque_nm": aux[:, L.A_TLOAD],
        "swash_moment_nm": aux[:, L.A_MSWASH],
        "pump_flow_lpm": aux[:, L.A_QPUMP] * lpm,
        "motor_flow_lpm": aux[:, L.A_QMOTOR] * lpm,
        "check1_flow_lpm": aux[:, L.A_QCV1] * lpm,
        "check2_flow_lpm": aux[:, L.A_QCV2] * lpm,
        "ipor1_flow_lpm": aux[:, L.A_QR1] * lpm,
        "ipor2_flow_lpm": aux[:, L.A_QR2] * lpm,
        "charge_relief_flow_lpm": aux[:, L.A_QCR] * lpm,
        "flush1_flow_lpm": aux[:, L.A_QF1] * lpm,
        "flush2_flow_lpm": aux[:, L.A_QF2] * lpm,
        "leakage_flow_lpm": aux[:, L.A_QLEAK] * lpm,
        "control_flow_lpm": aux[:, L.A_QCTRL] * lpm,
        "charge_pump_flow_lpm": aux[:, L.A_QCP] * lpm,
        "forward_current_a": np.interp(t_out, table[0], table[1]),
        "reverse_current_a": np.interp(t_out, table[0], table[2]),
    }
    if per_piston:
        for i in range(L.Z):
            d[f"pump_piston{i}_bar"] = to_bar(y_out[:, L.PP0 + i])
        for i in range(L.Z):
            d[f"motor_piston{i}_bar"] = to_bar(y_out[:, L.PM0 + i])
    df = pd.DataFrame(d, index=pd.Index(t_out, name="t_s"))
    return df


def _aux_rows(y_out, t_out, table, P, aux):
    _aux_kernel(y_out, t_out, table, P, aux)


from numba import njit  # noqa: E402

from ._jit import JIT  # noqa: E402


@njit(**JIT)
def _aux_kernel(y_out, t_out, table, P, aux):
    f, dg, bk, ck, e, row = C.workspace()
    u = np.zeros(L.N_INPUT)
    for j in range(t_out.size):
        I.inputs_at(table, t_out[j], u)
        C.evaluate(y_out[j], u, P, f, dg, bk, ck, e, False, row)
        aux[j, :] = row


def check_run_arguments(params, scenario=None, settings=None) -> None:
    """TypeError naming the argument when ``simulate`` / ``evaluate_ctqs`` get something
    that is not a Params, a scenario (``scenarios.Scenario``) or SolverSettings.

    Parameters
    ----------
    params : object
        Should be a Params.
    scenario : object, optional
        Should be a Scenario.
    settings : object, optional
        Should be SolverSettings.

    Raises
    ------
    TypeError
        One of them is not what it should be.
    """
    if not isinstance(params, Params):
        raise TypeError(f"params must be a highfid.Params, got {type(params).__name__} "
                        f"({params!r:.60}); e.g. Params.nominal().replace(...)")
    if scenario is not None and not (hasattr(scenario, "inputs") and hasattr(scenario, "t_end")
                                     and hasattr(scenario, "output_times")):
        raise TypeError(f"scenario must be a highfid.scenarios.Scenario, got "
                        f"{type(scenario).__name__} ({scenario!r:.60}); e.g. "
                        "scenarios.start_from_rest(params)")
    if settings is not None and not isinstance(settings, SolverSettings):
        raise TypeError(f"settings must be a highfid.SolverSettings, got "
                        f"{type(settings).__name__}")


def simulate(params: Params, scenario, settings: SolverSettings | None = None,
             per_piston: bool = False) -> Result:
    """Run ``scenario`` (see ``scenarios``) on ``params`` and return its ``Result``.

    Raises SimulationError with the time and state when the integration fails.

    Parameters
    ----------
    params : Params
        The design.
    scenario : Scenario
        The run.
    settings : SolverSettings, optional
        The solver settings (default ``SolverSettings()``).
    per_piston : bool
        Also record every chamber pressure.

    Returns
    -------
    Result
        The run.

    Raises
    ------
    SimulationError
        The integration failed.
    TypeError
        An argument of the wrong type.
    """
    check_run_arguments(params, scenario, settings)
    settings = settings or SolverSettings()
    table = scenario.inputs.table()
    t_out = scenario.output_times()
    y0 = initial_state(params, omega_m=scenario.initial_motor_speed_rpm * RPM,
                       alpha=scenario.initial_stroke * params.pump_max_swash_angle,
                       side_dp=scenario.initial_side_dp)
    t0 = time.perf_counter()
    y_out, st = run_states(params, table, scenario.t_end, t_out, y0, settings)
    wall = time.perf_counter() - t0
    sig = signals_from_states(params, table, t_out, y_out, per_piston, settings)
    st["realtime_factor"] = scenario.t_end / wall if wall > 0 else float("inf")
    return Result(signals=sig, params=params, scenario=scenario, stats=st, wall_s=wall,
                  states=y_out, settings=settings)


def extend(result: Result, scenario, settings: SolverSettings | None = None) -> Result:
    """Continue ``result`` to the end of ``scenario``: the same run made longer.

    ``scenario`` must have the inputs of ``result.scenario`` and a later ``t_end`` (for
    instance a neutral phase held longer). The integration restarts from the last state
    (its first step is BDF1, as at any start), so the signals up to the old end are kept
    as they were and the new ones follow; solver statistics add up. ``settings`` (default
    the run's own) apply to the new part and become the result's.

    Parameters
    ----------
    result : Result
        The run so far.
    scenario : Scenario
        The same inputs, a later ``t_end``.
    settings : SolverSettings, optional
        The settings of the new part.

    Returns
    -------
    Result
        The longer run.

    Raises
    ------
    SimulationError
        The integration failed.
    """
    old = result.scenario
    if scenario.t_end <= old.t_end:
        raise ValueError(f"extend: t_end {scenario.t_end:g} s is not beyond {old.t_end:g} s")
    settings = settings or result.settings or SolverSettings()
    table = scenario.inputs.table()
    t_all = scenario.output_times()
    t_out = t_all[t_all > old.t_end + 1e-12]
    t0 = time.perf_counter()
    y_out, st = run_states(result.params, table, scenario.t_end, t_out, result.states[-1],
                           settings, t0=old.t_end)
    wall = time.perf_counter() - t0
    sig = signals_from_states(result.params, table, t_out, y_out,
                              any(c.startswith("pump_piston") for c in result.signals),
                              settings)
    stats = {k: result.stats.get(k, 0) + v for k, v in st.items()}
    stats["max_newton_iterations"] = max(result.stats.get("max_newton_iterations", 0),
                                         st["max_newton_iterations"])
    total = result.wall_s + wall
    stats["realtime_factor"] = scenario.t_end / total if total > 0 else float("inf")
    return Result(signals=pd.concat([result.signals, sig]), params=result.params,
                  scenario=scenario, stats=stats, wall_s=total,
                  states=np.concatenate([result.states, y_out]), settings=settings)
