"""The CTQ estimators (MODEL.md section 4): each CTQ as a number of a window of one run's
signals, over whole cycles of what repeats in it (motor pitches, pump revolutions, the
beat of pump and motor ripple). The runs that give the windows are ``ctq_runs``; the
guard that the windows have settled and the lengthening of the runs is ``settling``;
``highfid.ctq`` is the public face of all three.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from . import pitch_fit
from .params import PSI, Z_PISTONS
from .simulate import SimulationError

MOTOR_PITCH_RAD = math.pi / Z_PISTONS
"""Period [rad] of a creeping motor's neutral pressure: the motor's kinematic torque
ripple has order 2z for odd z (MODEL.md 6), so the pressure that holds its friction
repeats every pi / z of shaft angle (+-0.8 % of the neutral pressure, +-0.2 psi)."""

MIN_PITCHES = 1
"""Whole motor pitches a creeping motor's neutral window holds at least."""

STALLED_PITCH_FRACTION = 0.02
"""A motor that turns by less than this fraction of MOTOR_PITCH_RAD over the neutral
window is stalled (its bristle deflects elastically, 1e-3 rad at most); a stalled loop
repeats with the pump shaft."""


class NotSettledError(SimulationError):
    """A CTQ window that has not settled: doubling it moves the value by more than 1%.

    Notes
    -----
    Raised by the estimators (a window without a whole cycle, a start whose peak has not
    passed) and by the settling guard (``settling.settled_value``); a subclass of
    ``SimulationError``, so a data set records the design as failed.
    """


class CreepTooSlowError(NotSettledError):
    """The motor creeps but turns by less than MIN_PITCHES in the window; ``needed_s`` is
    the window [s] that holds them at the measured creep speed.

    Parameters
    ----------
    message : str
        What was measured, in words.
    needed_s : float
        The neutral window [s] that would hold MIN_PITCHES at the measured creep speed.
    """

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

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s], increasing (need not be uniform).
    x : numpy.ndarray
        The signal at ``t`` (any unit).
    t0, t1 : float
        The window [s], t0 < t1.

    Returns
    -------
    float
        The weighted mean, in the unit of ``x``.

    Examples
    --------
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
    ``theta``.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s].
    theta : numpy.ndarray
        A shaft angle (or angle difference) at ``t`` [rad]; need not be monotonic.
    t_start, t_end : float
        The window [s].
    period : float
        The cycle [rad], default one revolution.
    min_cycles : int
        Whole cycles the span must hold at least.

    Returns
    -------
    numpy.ndarray of bool
        The samples of the span.

    Raises
    ------
    NotSettledError
        The window holds fewer than ``min_cycles`` cycles.
    """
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
    """``whole_cycles`` of one revolution of ``theta`` [rad].

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s].
    theta : numpy.ndarray
        Shaft angle at ``t`` [rad].
    t_start, t_end : float
        The window [s].

    Returns
    -------
    numpy.ndarray of bool
        The samples of the span (``whole_cycles`` with period 2 pi).
    """
    return whole_cycles(t, theta, t_start, t_end, 2.0 * math.pi)


def neutral_regime(signals: pd.DataFrame, t_start: float, t_end: float) -> tuple[str, float]:
    """('creeping' | 'stalled', mean motor speed [rad/s]) over [t_start, t_end].

    Raises ``CreepTooSlowError`` for a motor that creeps by less than one pitch.

    Parameters
    ----------
    signals : pandas.DataFrame
        A run's signals indexed by time [s], with ``theta_m_rad``.
    t_start, t_end : float
        The neutral window [s].

    Returns
    -------
    regime : str
        ``"creeping"`` (the motor turns by MIN_PITCHES pitches or more) or ``"stalled"``
        (by at most STALLED_PITCH_FRACTION of a pitch).
    speed : float
        The motor's mean speed over the window [rad/s], its absolute value.

    Raises
    ------
    CreepTooSlowError
        The motor creeps by more than a stall and less than MIN_PITCHES pitches.
    """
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

    Parameters
    ----------
    signals : pandas.DataFrame
        A run's signals indexed by time [s]: ``p1_bar``, ``p2_bar`` [bar], ``theta_m_rad``,
        ``theta_p_rad`` [rad].
    t_start, t_end : float
        The neutral window [s].
    sub_pitch : bool
        Give a motor creeping by less than a pitch the sub-pitch estimate instead of raising.
    plate_index : float
        The motor's valve-plate index (``Params.motor_plate_index``).

    Returns
    -------
    float
        The neutral pressure [psi] (|p1 - p2| [bar] times 1e5 / PSI).

    Raises
    ------
    CreepTooSlowError
        The motor creeps by less than a pitch and ``sub_pitch`` is False.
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

    Parameters
    ----------
    signals : pandas.DataFrame
        A run's signals indexed by time [s]: ``motor_torque_nm`` [N m], ``theta_m_rad`` and
        ``theta_p_rad`` [rad].
    t_start, t_end : float
        The steady loaded window [s].

    Returns
    -------
    float
        The ripple [%]: mean peak-to-peak of the revolutions over |mean torque| times 100.

    Raises
    ------
    NotSettledError
        The window holds less than one motor revolution.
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

    Parameters
    ----------
    signals : pandas.DataFrame
        The start run's signals, with ``motor_torque_nm`` [N m].

    Returns
    -------
    float
        The peak |motor torque| [N m].

    Raises
    ------
    NotSettledError
        The last tenth of the run is still at 90 % of the peak or more.
    """
    tq = np.abs(signals["motor_torque_nm"].values)
    peak = float(tq.max())
    tail = tq[int(0.9 * tq.size):]
    if tail.size and tail.max() >= 0.9 * peak:
        raise NotSettledError(f"starting torque still at {tail.max():.1f} of its peak "
                              f"{peak:.1f} N m at the end of the run")
    return peak
