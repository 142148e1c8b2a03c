"""The settling policy of the CTQs (MODEL.md section 4): a windowed CTQ is also taken over
the doubled window and must move by less than SETTLE_TOL, else its run is lengthened
(neutral windows up to MAX_NEUTRAL_WINDOW_S, ripple windows by SETTLE_TRIES); a motor
stalled at neutral gets the mean of its two levels, one that creeps by less than a pitch
in the longest window the sub-pitch estimate.
"""
from __future__ import annotations

import dataclasses
import logging
import math

import pandas as pd

from . import pitch_fit
from . import scenarios as S
from . import stalled
from .params import Params
from .pitch_fit import SUB_PITCH_METHOD
from .simulate import SolverSettings
from .ctq_estimators import (MOTOR_PITCH_RAD, CreepTooSlowError, NotSettledError,
                              neutral_pressure_psi, neutral_regime, torque_ripple_pct)
from .ctq_runs import extend_to_neutral, run_to_neutral, run_with_ripple_window

SETTLE_TOL = 0.01
"""Largest relative change of a CTQ when its window is doubled (MODEL.md 4: under 1%)."""


NEUTRAL_SETTLE_ABS_PSI = 0.05
"""Absolute floor [psi] of the neutral settling guard: a neutral pressure near zero (a
stalled design with almost no residual flow) has settled when doubling its window
moves it by less than this, even if that is more than SETTLE_TOL of its value."""

HANN_PITCHES = 2
"""Whole pitches the window of a creeping motor is lengthened to hold (up to
MAX_NEUTRAL_WINDOW_S). Over two or more the Hann mean (``hann_mean``) is exact for the
pitch-periodic pressure and also takes whole cycles of a stick-slip oscillation of the
loop; the plain mean of a single pitch is exact only for the first. Measured on design
47e978917539b094 (1367 rpm, creeping 1 pitch/s in stick-slip at 3.3 Hz, dp 30-37 psi):
the window held 1.992 pitches at the default smoothing (plain mean of one pitch, 33.89
psi) and 2.001 with it halved (Hann mean, 33.59 psi)."""

MAX_NEUTRAL_WINDOW_S = 30.0
"""Longest neutral window [s]: a motor that creeps by less than MIN_PITCHES in it (it is
within a hair of stalling) gets the sub-pitch estimate (SUB_PITCH_METHOD) over it."""

LOG = logging.getLogger("highfid.ctq")
"""The CTQs' log (the name of the module users import)."""


def settled_pair(v1: float, v2: float, abs_tol: float = 0.0) -> bool:
    """The settling guard: the window's value ``v1`` and the doubled window's ``v2`` differ
    by at most SETTLE_TOL of ``v1`` (or ``abs_tol``, if larger).

    Parameters
    ----------
    v1, v2 : float
        The value over the window and over the doubled window (the CTQ's unit).
    abs_tol : float
        An absolute floor of the tolerance (the CTQ's unit).

    Returns
    -------
    bool
        Whether ``|v1 - v2| <= max(SETTLE_TOL |v1|, abs_tol, 1e-12)``.
    """
    return abs(v1 - v2) <= max(SETTLE_TOL * abs(v1), abs_tol, 1e-12)


def settled_value(fn, signals, t_start: float, t_end: float, name: str, strict: bool,
                  abs_tol: float = 0.0):
    """``fn`` over the window and over the doubled window; guard the difference (SETTLE_TOL
    of the value, or ``abs_tol`` in the CTQ's unit if that is larger).

    Parameters
    ----------
    fn : callable
        An estimator ``fn(signals, t_start, t_end) -> float`` (``neutral_pressure_psi``,
        ``torque_ripple_pct``).
    signals : pandas.DataFrame
        The run's signals.
    t_start, t_end : float
        The window [s]; the doubled window ends at ``t_end`` too.
    name : str
        The CTQ's name, for the error.
    strict : bool
        Raise when the guard fails, else return the flag.
    abs_tol : float
        Absolute floor of the tolerance (the CTQ's unit).

    Returns
    -------
    value : float
        ``fn`` over the window.
    settled : bool
        Whether it passed the guard (``settled_pair``).

    Raises
    ------
    NotSettledError
        With ``strict``, the guard failed.
    """
    v1 = fn(signals, t_start, t_end)
    v2 = fn(signals, t_end - 2.0 * (t_end - t_start), t_end)
    ok = settled_pair(v1, v2, abs_tol)
    if not ok and strict:
        raise NotSettledError(f"{name} has not settled: {v1:.4g} over the window, {v2:.4g} "
                              f"over the doubled window (limit {SETTLE_TOL:.0%})")
    return v1, ok


SETTLE_TRIES = (1.0, 2.5, 6.0)
"""Multiples of the ripple window tried in turn until it has settled."""

NEUTRAL_WINDOW_GROWTH = 2.5
"""Factor by which a neutral window that has not settled is lengthened."""


def settled_sub_pitch(signals: pd.DataFrame, t_start: float, t_end: float,
                      plate_index: float = 0.0):
    """Neutral value [psi] of a window whose motor creeps by less than a pitch in it or in
    the doubled window, and the settling guard on it: (value, settled, estimate).

    The window's value is the sub-pitch estimate (``pitch_fit.sub_pitch_neutral``, its
    SubPitchEstimate returned) where the motor creeps by less than a pitch in the window;
    a window in which it has come to rest keeps the stalled mean (estimate None). The
    doubled window's value, for the guard (``settled_pair``), is its whole-cycle mean
    where that exists, else its own sub-pitch estimate.

    Parameters
    ----------
    signals : pandas.DataFrame
        The run's signals.
    t_start, t_end : float
        The (longest) neutral window [s].
    plate_index : float
        The motor's valve-plate index.

    Returns
    -------
    value : float
        The neutral pressure [psi].
    settled : bool
        The settling guard's verdict.
    estimate : SubPitchEstimate or None
        The sub-pitch estimate, or None where the motor has come to rest in the window.
    """
    try:
        neutral_regime(signals, t_start, t_end)
        estimate = None
        v1 = neutral_pressure_psi(signals, t_start, t_end)
    except CreepTooSlowError:
        estimate = pitch_fit.sub_pitch_neutral_of(signals, t_start, t_end, plate_index)
        v1 = estimate.value_psi
    v2 = neutral_pressure_psi(signals, t_end - 2.0 * (t_end - t_start), t_end,
                              sub_pitch=True, plate_index=plate_index)
    return v1, settled_pair(v1, v2, NEUTRAL_SETTLE_ABS_PSI), estimate


def settled_neutral(params: Params, direction: int, settings=None, strict: bool = True,
                    ripple: bool = False, info: dict | None = None):
    """Neutral pressure [psi] of one direction, the run lengthened until it has settled.

    Returns (value, settled, result). The phase lengths are the formulation's
    (``SolverSettings.formulation``, ``highfid.formulation``): the neutral phase holds
    ``neutral_settle_s`` and twice the window, and runs at the neutral settings
    (``extend_to_neutral``). The run is continued (``simulate.extend``) with a longer
    window while the motor creeps by less than HANN_PITCHES pitches in it (to that many
    at the measured creep speed) or while doubling the window moves the value by more
    than SETTLE_TOL (the window moved later up to ``unsettled_shifts`` times, then
    lengthened by NEUTRAL_WINDOW_GROWTH), up to MAX_NEUTRAL_WINDOW_S. A motor stalled
    in the window gets the mean of its two levels (``stalled_levels``, ``info['method']``
    STALLED_METHOD and ``levels_psi``). A motor that still creeps by less
    than a pitch there (in the window or in the doubled one) gets the sub-pitch estimate
    (``settled_sub_pitch``, SUB_PITCH_METHOD), the only place it is used. A run that
    never settles raises ``NotSettledError`` (``strict``) or comes back flagged. With
    ``ripple`` the ripple window of the loaded phase is integrated at the ripple's
    tolerance (``run_with_ripple_window``), so that the result also gives the torque
    ripple. ``info``, if given, receives ``method`` (SUB_PITCH_METHOD or
    ``"whole cycles"``), ``error_bound_psi`` (the sub-pitch estimate's bound, NaN for a
    whole-cycle mean, whose accuracy is the settling guard's) and ``estimate`` (the
    SubPitchEstimate or None).

    Parameters
    ----------
    params : Params
        The design.
    direction : int
        +1 forward-to-neutral, -1 reverse-to-neutral.
    settings : SolverSettings, optional
        The solver settings and formulation (default ``SolverSettings()``).
    strict : bool
        Raise when the window never settles, else return it flagged.
    ripple : bool
        Integrate the ripple window at the ripple's tolerance (the forward run gives the
        torque ripple too).
    info : dict, optional
        Receives ``method``, ``error_bound_psi`` [psi] and ``estimate`` (and ``levels_psi``
        for a stalled motor).

    Returns
    -------
    value : float
        The neutral pressure [psi].
    settled : bool
        Whether it passed the settling guard.
    result : Result
        The last run.

    Raises
    ------
    NotSettledError
        With ``strict``, no window up to MAX_NEUTRAL_WINDOW_S settled.
    SimulationError
        A run failed.
    """
    if info is not None:
        info.update(method="whole cycles", error_bound_psi=math.nan, estimate=None)
    name = "neutral_pressure_fn_psi" if direction > 0 else "neutral_pressure_rn_psi"
    f = (settings or SolverSettings()).phases()
    loaded = f.ripple_loaded_s if ripple else f.reverse_loaded_s
    window = f.neutral_window_s
    sc = S.to_neutral(params, direction, window, loaded, f)
    res = run_to_neutral(params, sc, settings, ripple)
    phases, shifts = f, 0
    while True:
        a, b = sc.meta["neutral_window"]
        try:
            value, ok = settled_value(neutral_pressure_psi, res.signals, a, b, name,
                                      strict=False, abs_tol=NEUTRAL_SETTLE_ABS_PSI)
            regime, speed = neutral_regime(res.signals, a, b)
            short = (regime == "creeping" and window < MAX_NEUTRAL_WINDOW_S
                     and speed * (b - a) < HANN_PITCHES * MOTOR_PITCH_RAD)
            if ok and not short:
                if regime == "stalled":
                    value, ok = _stalled_result(params, res, name, value, settings, info)
                return value, ok, res
            if short:
                why = f"{name}: the motor creeps less than {HANN_PITCHES} pitches in the window"
                grow = max(1.1 * HANN_PITCHES * MOTOR_PITCH_RAD / speed, 1.5 * window)
            else:
                why = f"{name} has not settled: {value:.4g} psi over the {window:.3g} s window"
                grow = NEUTRAL_WINDOW_GROWTH * window
                if shifts < f.unsettled_shifts:
                    # the doubled window still holds the transient: settle one window
                    # longer, the window kept
                    shifts += 1
                    phases = dataclasses.replace(
                        phases, neutral_settle_s=phases.neutral_settle_s + window)
                    grow = window
        except CreepTooSlowError as exc:
            if window >= MAX_NEUTRAL_WINDOW_S:
                return _sub_pitch_result(params, res, name, strict, info, settings)
            value, ok, why = math.nan, False, f"{name}: {exc}"
            grow = max(exc.needed_s, 1.5 * window)
        if window >= MAX_NEUTRAL_WINDOW_S:
            if strict:
                raise NotSettledError(f"{why} (longest window {MAX_NEUTRAL_WINDOW_S:g} s)")
            return value, False, res
        window = min(grow, MAX_NEUTRAL_WINDOW_S)
        sc = S.to_neutral(params, direction, window, loaded, phases)
        res = extend_to_neutral(res, sc, settings)


STALLED_METHOD = "mean of the two piston-set levels of the stalled motor"
"""``info['method']`` of a motor stalled in the neutral window (``stalled``)."""


def stalled_levels(params: Params, result, name: str, settings=None):
    """The two levels [psi] of a motor stalled at neutral (``stalled``): the settled
    neutral state of ``result`` continued with the motor turned to each level's angle.
    Returns ((level_a, level_b), settled), or None where the motor does not stay stalled
    at one of the angles (it breaks away there: a design at the stall boundary).

    Parameters
    ----------
    params : Params
        The design.
    result : Result
        The settled neutral run of a motor stalled in the window.
    name : str
        The CTQ's name, for the guard's messages.
    settings : SolverSettings, optional
        The run's settings (their neutral settings continue it).

    Returns
    -------
    tuple or None
        ((level_a, level_b) [psi], settled), or None where the motor breaks away at one of
        the level angles.
    """
    theta = float(result.signals["theta_m_rad"].values[-1])
    levels, settled = [], True
    for angle in stalled.level_angles(theta, params.motor_plate_index):
        run = stalled.level_run(result, angle, (settings or SolverSettings()).neutral())
        a, b = stalled.level_window(run)
        try:
            if neutral_regime(run.signals, 2.0 * a - b, b)[0] != "stalled":
                return None
        except CreepTooSlowError:
            return None
        v, ok = settled_value(neutral_pressure_psi, run.signals, a, b, name, strict=False,
                              abs_tol=NEUTRAL_SETTLE_ABS_PSI)
        levels.append(v)
        settled = settled and ok
    return tuple(levels), settled


def _stalled_result(params: Params, res, name: str, value: float, settings,
                    info: dict | None):
    """``settled_neutral``'s (value, settled) for a motor stalled in the window: the mean
    of its two levels (``stalled_levels``), or the stop angle's ``value`` where the motor
    breaks away at one of the level angles."""
    found = stalled_levels(params, res, name, settings)
    if found is None:
        LOG.info("%s: %.4f psi at the stop angle; the motor breaks away at a level angle",
                 name, value)
        return value, True
    (lo, hi), ok = found
    LOG.info("%s: stalled, levels %.4f / %.4f psi (stop angle %.4f)", name, lo, hi, value)
    if info is not None:
        info.update(method=STALLED_METHOD, levels_psi=(lo, hi))
    return 0.5 * (lo + hi), ok


def _sub_pitch_result(params: Params, res, name: str, strict: bool, info: dict | None,
                      settings=None):
    """``settled_neutral``'s return for a motor creeping by less than a pitch in the
    longest window (``settled_sub_pitch``). A motor that has come to rest in that window
    is stalled there: it gets the stalled label, the mean of its two levels
    (``_stalled_result``), as in a window that settled at once. Its value at the stop
    angle had been the label before: design 628d2a448fa8b5fe of d500 (``--n 500 --seed 21``),
    1691 rpm, read 33.18 psi after the forward run and 32.78 after the reverse one, whose
    motor stopped elsewhere; its two levels are 32.780 / 32.779 psi."""
    a, b = res.scenario.meta["neutral_window"]
    value, ok, est = settled_sub_pitch(res.signals, a, b, params.motor_plate_index)
    if est is not None:
        LOG.info("%s: sub-pitch estimate %.4f +- %.4f psi (%.3f pitch in %.3g s, %s)", name,
                 est.value_psi, est.bound_psi, est.pitches, b - a,
                 "stalls" if est.stalls else "creeps")
        if info is not None:
            info.update(method=SUB_PITCH_METHOD, error_bound_psi=est.bound_psi, estimate=est)
    else:
        LOG.info("%s: %.4f psi at the stop angle, stalled in the window; the doubled "
                 "window's motor creeps by less than a pitch", name, value)
        value, ok = _stalled_result(params, res, name, value, settings, info)
    if not ok and strict:
        raise NotSettledError(f"{name} has not settled: {value:.4g} psi over the "
                              f"{b - a:.3g} s window (sub-pitch estimate), the doubled "
                              f"window differs by more than {SETTLE_TOL:.0%} "
                              f"(longest window {MAX_NEUTRAL_WINDOW_S:g} s)")
    return value, ok, res


def settled_ripple(params: Params, settings=None, strict: bool = True):
    """Torque ripple [%] from a longer steady loaded run, for designs whose loaded phase
    of the forward run has not settled: a slowly decaying line/flywheel oscillation, or
    a beat of pump and motor ripple that a short window averages poorly. Run and window
    grow together (SETTLE_TRIES). Returns (value, settled).

    Parameters
    ----------
    params : Params
        The design.
    settings : SolverSettings, optional
        The solver settings and formulation.
    strict : bool
        Raise when no window settles, else return it flagged.

    Returns
    -------
    value : float
        The torque ripple [%].
    settled : bool
        Whether it passed the settling guard.

    Raises
    ------
    NotSettledError
        With ``strict``, the longest window (SETTLE_TRIES[-1]) has not settled.
    """
    f = (settings or SolverSettings()).phases()
    for mult in SETTLE_TRIES[1:]:
        sc = S.ripple(params, window_s=f.ripple_window_s * mult, phases=f)
        res = run_with_ripple_window(params, sc, settings)
        a, b = sc.meta["ripple_window"]
        value, ok = settled_value(torque_ripple_pct, res.signals, a, b, "torque_ripple_pct",
                                  strict=False)
        if ok:
            return value, ok
    if strict:
        raise NotSettledError(f"torque_ripple_pct has not settled over a "
                              f"{f.ripple_window_s * SETTLE_TRIES[-1]:.1f} s window")
    return value, ok
