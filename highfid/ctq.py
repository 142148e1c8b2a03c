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
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time

import numpy as np
import pandas as pd

from . import pitch_fit
from . import scenarios as S
from . import stalled
from .params import PSI, RPM, Params, Z_PISTONS
from .pitch_fit import SUB_PITCH_METHOD
from .simulate import SimulationError, SolverSettings, check_run_arguments, extend, simulate

CTQ_NAMES = ("neutral_pressure_fn_psi", "neutral_pressure_rn_psi", "starting_torque_nm",
             "torque_ripple_pct")
SETTLE_TOL = 0.01
"""Largest relative change of a CTQ when its window is doubled (MODEL.md 4: under 1%)."""


NEUTRAL_SETTLE_ABS_PSI = 0.05
"""Absolute floor [psi] of the neutral settling guard: a neutral pressure near zero (a
stalled design with almost no residual flow) has settled when doubling its window
moves it by less than this, even if that is more than SETTLE_TOL of its value."""

MOTOR_PITCH_RAD = math.pi / Z_PISTONS
"""Period [rad] of a creeping motor's neutral pressure: the motor's kinematic torque
ripple has order 2z for odd z (MODEL.md 6), so the pressure that holds its friction
repeats every pi / z of shaft angle (+-0.8 % of the neutral pressure, +-0.2 psi)."""

MIN_PITCHES = 1
"""Whole motor pitches a creeping motor's neutral window holds at least."""

HANN_PITCHES = 2
"""Whole pitches the window of a creeping motor is lengthened to hold (up to
MAX_NEUTRAL_WINDOW_S). Over two or more the Hann mean (``hann_mean``) is exact for the
pitch-periodic pressure and also takes whole cycles of a stick-slip oscillation of the
loop; the plain mean of a single pitch is exact only for the first. Measured on design
47e978917539b094 (1367 rpm, creeping 1 pitch/s in stick-slip at 3.3 Hz, dp 30-37 psi):
the window held 1.992 pitches at the default smoothing (plain mean of one pitch, 33.89
psi) and 2.001 with it halved (Hann mean, 33.59 psi)."""

STALLED_PITCH_FRACTION = 0.02
"""A motor that turns by less than this fraction of MOTOR_PITCH_RAD over the neutral
window is stalled (its bristle deflects elastically, 1e-3 rad at most); a stalled loop
repeats with the pump shaft."""

MAX_NEUTRAL_WINDOW_S = 30.0
"""Longest neutral window [s]: a motor that creeps by less than MIN_PITCHES in it (it is
within a hair of stalling) gets the sub-pitch estimate (SUB_PITCH_METHOD) over it."""

LOG = logging.getLogger(__name__)


class NotSettledError(SimulationError):
    """A CTQ window that has not settled: doubling it moves the value by more than 1%."""


class CreepTooSlowError(NotSettledError):
    """The motor creeps but turns by less than MIN_PITCHES in the window; ``needed_s`` is
    the window [s] that holds them at the measured creep speed."""

    def __init__(self, message, needed_s):
        super().__init__(message)
        self.needed_s = needed_s


def hann_mean(t: np.ndarray, x: np.ndarray, t0: float, t1: float) -> float:
    """Mean of ``x`` over [t0, t1] weighted by a Hann window, sin^2(pi (t - t0) / (t1 - t0)).

    For a signal made of a constant and periodic parts, the plain mean over a fixed span
    carries an error of the order of each part's amplitude times its period over the
    span (the partial cycle at the ends); the Hann weight brings it down by the window's
    sidelobes (-31 dB, falling as (period / span)^3), and makes it vanish for a part that
    repeats a whole number (>= 2) of times in the span. So the neutral pressure of a loop
    whose motor creeps (its pitch), whose pump turns (its revolution) and whose loop may
    hunt at its own frequency is its mean over whole cycles of all of them, without
    having to know the cycles of each. ``t`` need not be uniform (trapezoidal weights).

    A mean of 3 with a unit sine of 7.3 cycles in the span: the plain mean is off by 3 %
    of the amplitude, the Hann mean by 0.05 %, and by nothing at 7 whole cycles:

    >>> t = np.linspace(0.0, 1.0, 20001)
    >>> x = 3.0 + np.sin(2 * np.pi * 7.3 * t)
    >>> round(float(np.mean(x)), 4), round(hann_mean(t, x, 0.0, 1.0), 4)
    (3.0286, 2.9995)
    >>> round(hann_mean(t, 3.0 + np.sin(2 * np.pi * 7.0 * t), 0.0, 1.0), 6)
    3.0
    """
    m = (t >= t0) & (t <= t1)
    ts, xs = t[m], x[m]
    w = np.sin(np.pi * (ts - t0) / (t1 - t0)) ** 2
    dt = np.gradient(ts)
    return float(np.sum(w * xs * dt) / np.sum(w * dt))


def whole_cycles(t: np.ndarray, theta: np.ndarray, t_start: float, t_end: float,
                 period: float = 2.0 * math.pi, min_cycles: int = 1):
    """Mask of the samples in the longest span ending at ``t_end`` that starts at or after
    ``t_start`` and covers a whole number (>= ``min_cycles``) of ``period`` [rad] of
    ``theta``."""
    t = np.asarray(t)
    theta = np.asarray(theta)
    th_end = np.interp(t_end, t, theta)
    th_start = np.interp(t_start, t, theta)
    turns = math.floor(abs(th_end - th_start) / period)
    if turns < min_cycles:
        raise NotSettledError(f"window {t_start:.3f}-{t_end:.3f} s holds less than "
                              f"{min_cycles} cycle(s) of {period:.4g} rad")
    target = th_end - math.copysign(turns * period, th_end - th_start)
    # the span starts where theta last crosses the target (theta need not be monotonic)
    seg = np.flatnonzero((t >= t_start) & (t <= t_end))
    d = theta[seg] - target
    cross = np.flatnonzero(np.sign(d[:-1]) != np.sign(d[1:]))
    if cross.size == 0:
        t0 = float(t[seg[0]])
    else:
        i = cross[-1]
        ta, tb = t[seg[i]], t[seg[i + 1]]
        t0 = float(ta + (tb - ta) * d[i] / (d[i] - d[i + 1]))
    return (t >= t0) & (t <= t_end)


def whole_revolutions(t: np.ndarray, theta: np.ndarray, t_start: float, t_end: float):
    """``whole_cycles`` of one revolution of ``theta`` [rad]."""
    return whole_cycles(t, theta, t_start, t_end, 2.0 * math.pi)


def neutral_regime(signals: pd.DataFrame, t_start: float, t_end: float) -> tuple[str, float]:
    """('creeping' | 'stalled', mean motor speed [rad/s]) over [t_start, t_end].

    Raises ``CreepTooSlowError`` for a motor that creeps by less than one pitch."""
    t = signals.index.values
    thm = signals["theta_m_rad"].values
    advance = abs(np.interp(t_end, t, thm) - np.interp(t_start, t, thm))
    speed = advance / (t_end - t_start)
    if advance >= MIN_PITCHES * MOTOR_PITCH_RAD:
        return "creeping", speed
    if advance <= STALLED_PITCH_FRACTION * MOTOR_PITCH_RAD:
        return "stalled", speed
    raise CreepTooSlowError(f"the motor creeps {advance:.3g} rad in the neutral window "
                            f"{t_start:.2f}-{t_end:.2f} s, less than {MIN_PITCHES} pitches",
                            needed_s=1.1 * MIN_PITCHES * MOTOR_PITCH_RAD / speed)


def neutral_pressure_psi(signals: pd.DataFrame, t_start: float, t_end: float,
                         sub_pitch: bool = False, plate_index: float = 0.0) -> float:
    """Mean |p1 - p2| [psi] over whole cycles of the neutral state within [t_start, t_end].

    A creeping motor (it turns by at least MIN_PITCHES in the window) holds a pressure
    that repeats with its shaft angle (MOTOR_PITCH_RAD): the span is a whole number of
    pitches, not a fixed time. A stalled loop repeats with the pump. Over a span of two
    or more cycles the mean is Hann-weighted (``hann_mean``): exact for the pattern that
    repeats in it, and it also takes whole cycles of the pump ripple and of any
    oscillation of the loop (a loop that hunts at neutral). A span of a single pitch (a
    motor creeping slowly, which does not hunt) takes the plain mean, exact for it.

    A motor that creeps by less than a pitch raises ``CreepTooSlowError``, or with
    ``sub_pitch`` gets the sub-pitch estimate (``pitch_fit.sub_pitch_neutral``, on the
    motor's valve-plate index ``plate_index``).
    """
    t = signals.index.values
    dp = np.abs(signals["p1_bar"].values - signals["p2_bar"].values)
    try:
        regime, _ = neutral_regime(signals, t_start, t_end)
    except CreepTooSlowError:
        if not sub_pitch:
            raise
        return pitch_fit.sub_pitch_neutral_of(signals, t_start, t_end, plate_index).value_psi
    if regime == "creeping":
        thm = signals["theta_m_rad"].values
        m = whole_cycles(t, thm, t_start, t_end, MOTOR_PITCH_RAD, MIN_PITCHES)
        pitches = round(abs(thm[m][-1] - thm[m][0]) / MOTOR_PITCH_RAD)
        if pitches < 2:
            return float(np.mean(dp[m])) * 1e5 / PSI
        return hann_mean(t, dp, float(t[m][0]), t_end) * 1e5 / PSI
    return hann_mean(t, dp, t_start, t_end) * 1e5 / PSI


BEAT_PERIOD_RAD = 2.0 * math.pi / Z_PISTONS
"""Period [rad] of the beat of the pump's and the motor's ripple, in the angle the pump
shaft gains on the motor shaft. Both ripple at orders z and 2z of their own shaft
(MODEL.md 6: order z once compressibility matters), so the torque pattern of a motor
revolution repeats when the pump has gained 2 pi / z. (Measured on a 7 s loaded run at
1000 rpm: binned by this phase the single revolutions' peak-to-peak scatter by 0.06 N m
around their pattern, by 0.075 with pi / z and 0.16 unbinned.) The motor runs slower than
the pump by its leakage slip (about 1 %), so a beat takes half a second to a second,
and the peak-to-peak of single revolutions swings by a tenth of the ripple over it."""


def torque_ripple_pct(signals: pd.DataFrame, t_start: float, t_end: float) -> float:
    """Motor torque peak-to-peak over |mean| [%], over whole motor revolutions and whole
    beats.

    The peak-to-peak is taken within each motor revolution and averaged, then divided by
    the mean torque. (A single peak-to-peak over many revolutions would be the extreme of
    the beat between the pump's and the motor's ripple, a statistic that never settles.)
    The revolutions average over the longest span ending at ``t_end`` that holds a whole
    number of beats (BEAT_PERIOD_RAD): revolutions counted back from ``t_end``, the first
    one weighted by the fraction of it inside the span (it may begin up to one
    revolution before ``t_start``). A window holding less than one beat (a motor without
    slip) takes the whole revolutions inside it.
    """
    t = signals.index.values
    thm = signals["theta_m_rad"].values
    tq_all = signals["motor_torque_nm"].values
    rel = signals["theta_p_rad"].values - thm
    r0, r1 = np.interp(t_start, t, rel), np.interp(t_end, t, rel)
    beats = math.floor(abs(r1 - r0) / BEAT_PERIOD_RAD)
    if beats < 1:
        m = whole_revolutions(t, thm, t_start, t_end)
        tq = tq_all[m]
        rev = np.floor(np.abs(thm[m] - thm[m][0]) / (2.0 * math.pi) + 1e-9).astype(int)
        pp = [np.ptp(tq[rev == k]) for k in range(max(int(rev.max()), 1))]
        return float(np.mean(pp) / abs(tq.mean()) * 100.0)
    span = whole_cycles(t, rel, t_start, t_end, BEAT_PERIOD_RAD)
    t_a = float(t[span][0])
    th_a, th_b = np.interp(t_a, t, thm), np.interp(t_end, t, thm)
    sense = 1.0 if th_b >= th_a else -1.0
    turns = abs(th_b - th_a) / (2.0 * math.pi)
    total = weight = 0.0
    for j in range(math.ceil(turns - 1e-9)):
        hi = th_b - sense * 2.0 * math.pi * j
        lo = hi - sense * 2.0 * math.pi
        inside = (sense * (thm - lo) >= 0.0) & (sense * (hi - thm) >= 0.0) & (t <= t_end)
        w = min(1.0, turns - j)
        total += w * np.ptp(tq_all[inside])
        weight += w
    return float(total / weight / abs(tq_all[span].mean()) * 100.0)


def starting_torque_nm(signals: pd.DataFrame) -> float:
    """Peak |motor shaft torque| [N m] of a start from rest.

    Guard: the start transient must be over by the end of the run (the last tenth of it
    stays below 90% of the peak), else the run was too short to contain the peak.
    """
    tq = np.abs(signals["motor_torque_nm"].values)
    peak = float(tq.max())
    tail = tq[int(0.9 * tq.size):]
    if tail.size and tail.max() >= 0.9 * peak:
        raise NotSettledError(f"starting torque still at {tail.max():.1f} of its peak "
                              f"{peak:.1f} N m at the end of the run")
    return peak


START_CHUNK_S = 0.1
"""The start from rest is run in pieces of this length [s] until its peak has passed."""
START_AFTER_PEAK_S = 0.15
"""Time [s] after the torque peak that the start is followed at least."""
START_BELOW_PEAK = 0.8
"""Fraction of the peak that the torque must stay below after it, over the last
START_AFTER_PEAK_S, for the start to end early. Past its peak (0.12-0.14 s after the
stroke step over the default space) the torque rings down with the line/flywheel
resonance at 0.3-0.6 of the peak and never returns to it; the guard of
``starting_torque_nm`` still checks the tail of the run."""


def run_start(params: Params, settings=None):
    """The start from rest (``scenarios.start_from_rest``), ended once its peak has passed:
    continued (``simulate.extend``) in START_CHUNK_S pieces until the torque has stayed
    below START_BELOW_PEAK of its peak for START_AFTER_PEAK_S, at most to the scenario's
    end (START_RUN_S)."""
    sc = S.start_from_rest(params)
    t = min(S.STROKE_STEP_S[1] + START_CHUNK_S, sc.t_end)
    res = simulate(params, dataclasses.replace(sc, t_end=t), settings)
    while t < sc.t_end - 1e-12:
        sig = res.signals
        tq = np.abs(sig["motor_torque_nm"].values)
        times = sig.index.values
        k = int(np.argmax(tq))
        recent = times >= t - START_AFTER_PEAK_S
        if times[k] <= t - START_AFTER_PEAK_S and tq[recent].max() < START_BELOW_PEAK * tq[k]:
            break
        t = min(t + START_CHUNK_S, sc.t_end)
        res = extend(res, dataclasses.replace(sc, t_end=t), settings)
    return res


def settled_pair(v1: float, v2: float, abs_tol: float = 0.0) -> bool:
    """The settling guard: the window's value ``v1`` and the doubled window's ``v2`` differ
    by at most SETTLE_TOL of ``v1`` (or ``abs_tol``, if larger)."""
    return abs(v1 - v2) <= max(SETTLE_TOL * abs(v1), abs_tol, 1e-12)


def settled_value(fn, signals, t_start: float, t_end: float, name: str, strict: bool,
                  abs_tol: float = 0.0):
    """``fn`` over the window and over the doubled window; guard the difference (SETTLE_TOL
    of the value, or ``abs_tol`` in the CTQ's unit if that is larger)."""
    v1 = fn(signals, t_start, t_end)
    v2 = fn(signals, t_end - 2.0 * (t_end - t_start), t_end)
    ok = settled_pair(v1, v2, abs_tol)
    if not ok and strict:
        raise NotSettledError(f"{name} has not settled: {v1:.4g} over the window, {v2:.4g} "
                              f"over the doubled window (limit {SETTLE_TOL:.0%})")
    return v1, ok


SETTLE_TRIES = (1.0, 2.5, 6.0)
"""Multiples of the ripple window tried in turn until it has settled."""

RIPPLE_LTE_FACTOR = 1.0 / 3.0
"""Factor on the chamber pressures' local-error tolerance inside the ripple window.

The ripple is a peak-to-peak of the torque, set by the chamber pressures through the
port transitions: at the run's tolerance (``SolverSettings.lte_pressure_chamber``, 0.3
bar) halving the step and tolerances moves it by 0.4 %, at a third of it by 0.1 %. The
tighter tolerance is spent only where the CTQ is taken (a fifth more steps over the
window), not over the whole run."""


def ripple_settings(settings: SolverSettings | None) -> SolverSettings:
    """``settings`` with the chamber tolerance of the ripple window (RIPPLE_LTE_FACTOR)."""
    s = settings or SolverSettings()
    return dataclasses.replace(s, lte_pressure_chamber=s.lte_pressure_chamber
                               * RIPPLE_LTE_FACTOR)


def run_with_ripple_window(params: Params, scenario, settings=None):
    """Run ``scenario`` with the ripple window (``meta['ripple_window']``) integrated at
    the ripple's tolerance (``ripple_settings``) and the rest at ``settings``."""
    a, b = scenario.meta["ripple_window"]
    # the first revolution of the ripple may begin one motor revolution before the window
    rev_s = 2.0 * math.pi / max(abs(scenario.initial_motor_speed_rpm) * RPM, 1.0)
    a = max(a - 1.2 * rev_s, 0.5 * a)
    res = simulate(params, dataclasses.replace(scenario, t_end=a), settings)
    res = extend(res, dataclasses.replace(scenario, t_end=b), ripple_settings(settings))
    if scenario.t_end > b + 1e-12:
        res = extend_to_neutral(res, scenario, settings)
    return res


def extend_to_neutral(res, scenario, settings=None):
    """``res`` continued to the end of ``scenario`` at ``settings``, its neutral phase
    (from ``meta['neutral_start']``) at the neutral settings (``SolverSettings.neutral``:
    the formulation's largest step). A reference formulation runs it in one piece."""
    s = settings or SolverSettings()
    t2 = scenario.meta.get("neutral_start")
    neutral = s.neutral()
    if neutral is not s and t2 is not None and res.scenario.t_end < t2 - 1e-12:
        res = extend(res, dataclasses.replace(scenario, t_end=t2), s)
    if scenario.t_end > res.scenario.t_end + 1e-12:
        at_neutral = t2 is not None and res.scenario.t_end >= t2 - 1e-12
        res = extend(res, scenario, neutral if at_neutral else s)
    return res


def run_to_neutral(params: Params, scenario, settings=None, ripple: bool = False):
    """Run a to-neutral ``scenario``: with ``ripple`` its ripple window at the ripple's
    tolerance (``run_with_ripple_window``); its neutral phase at the neutral settings
    (``extend_to_neutral``)."""
    if ripple:
        return run_with_ripple_window(params, scenario, settings)
    s = settings or SolverSettings()
    end = scenario.t_end if s.neutral() is s else scenario.meta["neutral_start"]
    res = simulate(params, dataclasses.replace(scenario, t_end=end), settings)
    return extend_to_neutral(res, scenario, s)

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
                return _sub_pitch_result(params, res, name, strict, info)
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
    at one of the angles (it breaks away there: a design at the stall boundary)."""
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


def _sub_pitch_result(params: Params, res, name: str, strict: bool, info: dict | None):
    """``settled_neutral``'s return for a motor creeping by less than a pitch in the
    longest window (``settled_sub_pitch``)."""
    a, b = res.scenario.meta["neutral_window"]
    value, ok, est = settled_sub_pitch(res.signals, a, b, params.motor_plate_index)
    if est is not None:
        LOG.info("%s: sub-pitch estimate %.4f +- %.4f psi (%.3f pitch in %.3g s, %s)", name,
                 est.value_psi, est.bound_psi, est.pitches, b - a,
                 "stalls" if est.stalls else "creeps")
        if info is not None:
            info.update(method=SUB_PITCH_METHOD, error_bound_psi=est.bound_psi, estimate=est)
    else:
        LOG.info("%s: %.4f psi, stalled in the window; the doubled window's motor creeps by "
                 "less than a pitch (sub-pitch estimate for the settling guard)", name, value)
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
    grow together (SETTLE_TRIES). Returns (value, settled)."""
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


def neutral_pressure_fn_psi(params: Params, settings=None) -> float:
    """Forward-to-neutral pressure [psi] of ``params`` (settled; see ``settled_neutral``)."""
    return settled_neutral(params, 1, settings)[0]


def neutral_pressure_rn_psi(params: Params, settings=None) -> float:
    """Reverse-to-neutral pressure [psi] of ``params`` (settled; see ``settled_neutral``)."""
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
