"""CTQ extraction (MODEL.md section 4): neutral pressures, starting torque, torque ripple.

Every model of the project predicts these four numbers under these definitions:

* ``neutral_pressure_fn_psi`` / ``neutral_pressure_rn_psi``: mean of |p1 - p2| over
  whole cycles of the settled neutral state at the end of the forward- /
  reverse-to-neutral run (``neutral_pressure_psi``): whole motor pitches while the
  motor creeps; while it is stalled, the mean of the two levels that the loop holds with
  4 and with 5 motor pistons on the high-pressure kidney, each over whole pump
  revolutions (``stalled``: the stop angle is history). A motor that creeps by less
  than a pitch in the longest window (MAX_NEUTRAL_WINDOW_S) gets the sub-pitch estimate
  instead (SUB_PITCH_METHOD, ``pitch_fit``), the pitch-periodic part removed, with its
  error bound (``settled_neutral``'s ``info``; ``<ctq>_error_bound_psi`` of
  ``evaluate_ctqs`` with ``strict=False``).
* ``starting_torque_nm``: peak |motor shaft torque| of the start from rest.
* ``torque_ripple_pct``: motor torque peak-to-peak over its mean, in percent, over whole
  motor revolutions of the steady loaded window (the loaded phase of the forward run);
  the peak-to-peak of each revolution, averaged over the window's revolutions.

Settling guard: each windowed CTQ is also computed over the window of twice the length
(ending at the same time); if the two differ by more than SETTLE_TOL the window has not
settled and ``NotSettledError`` is raised (or, with ``strict=False``, the CTQ is
reported with ``<name>_settled = False``): a wrong number is never returned quietly.

The estimators are in ``ctq_estimators``, the scenario runs in ``ctq_runs`` and the
settling policy in ``settling``; this module holds the CTQs of a design
(``evaluate_ctqs``), those one scenario's run gives (``scenario_run``, ``hst sim``), and
names the others' public parts.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from .params import Params
from .scenarios import SCENARIOS
from .simulate import Result, SolverSettings, check_run_arguments, simulate
from .ctq_estimators import (BEAT_PERIOD_RAD, MIN_PITCHES, MOTOR_PITCH_RAD,  # noqa: F401
                              STALLED_PITCH_FRACTION, CreepTooSlowError, NotSettledError,
                              hann_mean, neutral_pressure_psi, neutral_regime,
                              starting_torque_nm, torque_ripple_pct, whole_cycles,
                              whole_revolutions)
from .ctq_runs import (RIPPLE_LTE_FACTOR, START_AFTER_PEAK_S,  # noqa: F401
                        START_BELOW_PEAK, START_CHUNK_S, extend_to_neutral, ripple_settings,
                        run_start, run_to_neutral, run_with_ripple_window)
from .settling import (HANN_PITCHES, MAX_NEUTRAL_WINDOW_S,  # noqa: F401
                            NEUTRAL_SETTLE_ABS_PSI, NEUTRAL_WINDOW_GROWTH, SETTLE_TOL,
                            SETTLE_TRIES, STALLED_METHOD, settled_neutral, settled_pair,
                            settled_ripple, settled_sub_pitch, settled_value,
                            stalled_levels)

NEUTRAL_CTQS = ("neutral_pressure_fn_psi", "neutral_pressure_rn_psi")
"""The two neutral pressures (forward- and reverse-to-neutral), the CTQs of the neutral
runs."""
CTQ_NAMES = (*NEUTRAL_CTQS, "starting_torque_nm", "torque_ripple_pct")
"""The four CTQs every model of the project predicts, in this order."""
CTQ_UNITS = {"neutral_pressure_fn_psi": "psi", "neutral_pressure_rn_psi": "psi",
             "starting_torque_nm": "N m", "torque_ripple_pct": "%"}
"""The unit of each CTQ, as tables, plots and messages write it."""


def neutral_pressure_fn_psi(params: Params, settings=None) -> float:
    """Forward-to-neutral pressure [psi] of ``params`` (settled; see ``settled_neutral``).

    Parameters
    ----------
    params : Params
        The design.
    settings : SolverSettings, optional
        The solver settings and formulation.

    Returns
    -------
    float
        The forward-to-neutral pressure [psi].

    Raises
    ------
    NotSettledError
        The neutral window never settled.
    """
    return settled_neutral(params, 1, settings)[0]


def neutral_pressure_rn_psi(params: Params, settings=None) -> float:
    """Reverse-to-neutral pressure [psi] of ``params`` (settled; see ``settled_neutral``).

    Parameters
    ----------
    params : Params
        The design.
    settings : SolverSettings, optional
        The solver settings and formulation.

    Returns
    -------
    float
        The reverse-to-neutral pressure [psi].

    Raises
    ------
    NotSettledError
        The neutral window never settled.
    """
    return settled_neutral(params, -1, settings)[0]


def evaluate_ctqs(params: Params, settings: SolverSettings | None = None,
                  strict: bool = True) -> dict:
    """Run the CTQ scenarios on ``params`` and return the four CTQs plus ``wall_s``.

    Three runs: forward-to-neutral (its loaded phase also gives the torque ripple),
    reverse-to-neutral and the start from rest. Raises ``SimulationError`` when a run
    fails and ``NotSettledError`` when a window has not settled (unless ``strict`` is
    False, which adds ``<ctq>_settled`` flags instead, and ``<ctq>_error_bound_psi`` for
    the two neutral pressures: the bound of a sub-pitch estimate, NaN for a whole-cycle
    mean; see ``settled_neutral``).

    Parameters
    ----------
    params : Params
        The design.
    settings : SolverSettings, optional
        The solver settings and formulation of the runs (default ``SolverSettings()``).
    strict : bool
        Raise on a window that has not settled, else flag it.

    Returns
    -------
    dict
        The four CTQ_NAMES (``neutral_pressure_fn_psi`` and ``neutral_pressure_rn_psi``
        [psi], ``starting_torque_nm`` [N m], ``torque_ripple_pct`` [%]) and ``wall_s`` [s];
        without ``strict`` also ``<ctq>_settled`` (bool) and ``<ctq>_error_bound_psi``
        [psi] of the two neutral pressures.

    Raises
    ------
    SimulationError
        A run failed.
    NotSettledError
        With ``strict``, a window has not settled.
    ValueError
        Bad parameters or settings (``simulate.check_run_arguments``).
    """
    check_run_arguments(params, None, settings)
    t0 = time.perf_counter()
    out: dict = {}
    flags: dict = {}
    bounds = {"neutral_pressure_fn_psi": {}, "neutral_pressure_rn_psi": {}}
    fn_v, fn_ok, fn_res = settled_neutral(params, 1, settings, strict, ripple=True,
                                          info=bounds["neutral_pressure_fn_psi"])
    out["neutral_pressure_fn_psi"], flags["neutral_pressure_fn_psi"] = fn_v, fn_ok
    a, b = fn_res.scenario.meta["ripple_window"]
    rip, ok = settled_value(torque_ripple_pct, fn_res.signals, a, b, "torque_ripple_pct",
                            strict=False)
    if not ok:
        rip, ok = settled_ripple(params, settings, strict)
    out["torque_ripple_pct"], flags["torque_ripple_pct"] = rip, ok
    rn_v, rn_ok, _ = settled_neutral(params, -1, settings, strict,
                                     info=bounds["neutral_pressure_rn_psi"])
    out["neutral_pressure_rn_psi"], flags["neutral_pressure_rn_psi"] = rn_v, rn_ok
    st = run_start(params, settings).signals
    try:
        out["starting_torque_nm"] = starting_torque_nm(st)
        flags["starting_torque_nm"] = True
    except NotSettledError:
        if strict:
            raise
        out["starting_torque_nm"] = float(np.abs(st["motor_torque_nm"]).max())
        flags["starting_torque_nm"] = False
    result = {k: out[k] for k in CTQ_NAMES}
    if not strict:
        result.update({f"{k}_settled": flags[k] for k in CTQ_NAMES})
        result.update({f"{k}_error_bound_psi": v["error_bound_psi"] for k, v in bounds.items()})
    result["wall_s"] = time.perf_counter() - t0
    return result


@dataclasses.dataclass
class ScenarioRun:
    """One scenario run on a design and its summary (``scenario_run``, ``hst sim``).

    Attributes
    ----------
    scenario : Scenario
        The scenario run.
    result : Result
        The run.
    summary : dict
        Its figures: ``scenario``, ``t_end_s`` [s], ``wall_s`` [s], ``realtime_factor``,
        ``steps``, ``max_newton_iterations``, the largest line pressures ``p1_max_bar`` and
        ``p2_max_bar`` [bar], the motor speed range ``omega_m_min_rpm`` /
        ``omega_m_max_rpm`` [rpm], the motor torque range ``torque_min_nm`` /
        ``torque_max_nm`` [N m], and the CTQ its windows give (``window_ctqs``).
    """
    scenario: object
    result: Result
    summary: dict


def window_ctqs(scenario, signals) -> dict:
    """The CTQ the windows of one run of ``scenario`` give, without the settling guard
    (``hst ctq`` lengthens the runs until they settle).

    Parameters
    ----------
    scenario : Scenario
        A scenario of ``highfid.scenarios``; its ``meta`` holds its windows [s].
    signals : pandas.DataFrame
        The run's signals.

    Returns
    -------
    dict
        A to-neutral run: ``neutral_pressure_psi`` [psi] (NaN with a ``neutral_note``
        where the motor creeps too slowly for its window), ``neutral_regime`` and
        ``motor_creep_rad_s`` [rad/s]; the forward-to-neutral and ripple runs:
        ``torque_ripple_pct`` [%]; the start: ``starting_torque_nm`` [N m].
    """
    extra = {}
    if scenario.name in ("forward_to_neutral", "reverse_to_neutral"):
        a, b = scenario.meta["neutral_window"]
        try:
            extra["neutral_pressure_psi"] = neutral_pressure_psi(signals, a, b)
            extra["neutral_regime"], extra["motor_creep_rad_s"] = neutral_regime(signals, a, b)
        except NotSettledError as exc:    # a slow creep: hst ctq lengthens the window
            extra["neutral_pressure_psi"] = float("nan")
            extra["neutral_note"] = f"{exc}; `hst ctq` lengthens the neutral window"
    if scenario.name in ("forward_to_neutral", "ripple"):
        a, b = scenario.meta["ripple_window"]
        extra["torque_ripple_pct"] = torque_ripple_pct(signals, a, b)
    if scenario.name == "start":
        extra["starting_torque_nm"] = starting_torque_nm(signals)
    return extra


def scenario_run(params: Params, name: str, dt: float | None = None,
                 per_piston: bool = False) -> ScenarioRun:
    """Run scenario ``name`` on design ``params`` and summarise it (``hst sim``).

    Parameters
    ----------
    params : Params
        The design.
    name : str
        A name of ``highfid.scenarios.SCENARIOS``.
    dt : float, optional
        Largest integration step [s] (default the solver's).
    per_piston : bool
        Also record every piston chamber pressure.

    Returns
    -------
    ScenarioRun
        The scenario, the run and its summary.
    """
    settings = SolverSettings(dt=dt) if dt else SolverSettings()
    sc = SCENARIOS[name](params)
    res = simulate(params, sc, settings, per_piston=per_piston)
    sig = res.signals
    summary = {"scenario": sc.name, "t_end_s": sc.t_end, "wall_s": round(res.wall_s, 3),
               "realtime_factor": round(res.stats["realtime_factor"], 2),
               "steps": res.stats["steps"],
               "max_newton_iterations": res.stats["max_newton_iterations"],
               "p1_max_bar": float(sig.p1_bar.max()), "p2_max_bar": float(sig.p2_bar.max()),
               "omega_m_min_rpm": float(sig.omega_m_rpm.min()),
               "omega_m_max_rpm": float(sig.omega_m_rpm.max()),
               "torque_min_nm": float(sig.motor_torque_nm.min()),
               "torque_max_nm": float(sig.motor_torque_nm.max())}
    summary.update(window_ctqs(sc, sig))
    return ScenarioRun(sc, res, summary)
