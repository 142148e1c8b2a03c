"""Neutral pressure of a motor that creeps by less than one pitch in the window.

MODEL.md section 4: "A creeping motor's loop pressure repeats with its piston pitch ...
Where the motor creeps too slowly to turn a whole pitch in a practical window (near its
breakaway torque), the mean may be estimated with that pitch-periodic part removed
(fitted on the motor's angle, or divided out by the kinematic ripple), with the
estimate's error bound; it must agree with the whole-pitch mean where both exist."

The method (SUB_PITCH_METHOD), one equation per function:

1. ``revolution_means``: |p1 - p2| averaged over whole pump revolutions (the pump
   ripple out exactly), with the motor angle and the time of each.
2. ``kinematic_ripple``: a creeping motor is quasi-static, so its hydraulic torque
   D dp k(theta) / (2 pi) holds the sliding friction, which does not move at creep
   speeds far below the Stribeck speed. The kinematic factor of 9 pistons, the
   high-pressure set's torque arm, is ``k = cos(index + phi)``, phi the set's offset
   from the kidney centre (within +-pitch/2; a piston crossing a dead centre makes the
   cusp). So ``dp(theta) = C / k(theta)``: the pitch-periodic part is known to a single
   factor (``friction_level``, least squares of dp on 1/k), and the pitch-angle mean of
   dp is ``C * mean(1/k)`` (``mean_inverse_ripple``).
3. The CTQ is a time mean over whole pitches, and the motor is slower where dp is high
   (more leakage leaves less flow to turn it): the linear flow balance
   ``omega = a - kappa dp`` (``flow_balance``, least squares over the window, a step
   where a piston crosses a dead centre) weights the pitch by 1 / omega
   (``time_weighted_pitch_mean``). If omega reaches zero within the pitch, the motor
   stalls where dp reaches a / kappa, and that is the neutral pressure.

Evidence (designs of the default space run for 240 s at neutral: fd074b5c05e4575a and
3af60341914fe85d, which creep 0.7 and 0.9 pitch per 30 s, two variants of the first with
a larger null offset, 1.8 and 3.5 pitches per 30 s, and 56fd6f294dfb214f and
6fd2eeba18786d5f, whose motors slow to a stop): dp k(theta) is constant along the pitch
to 0.001 psi of 35 psi, so the kinematic ripple (+-0.8 %) is the whole pitch-periodic
part. From 0.3-1 pitch (windows of 15 and 30 s) the fit of C gave the pitch-angle mean
within 0.002 psi; least squares on 1 and K harmonics of the pitch (K = 1, 2, 3) were
off by up to 0.04 psi, and by up to 0.6 psi with a drift term (over less than a pitch a
drift and the first harmonic are nearly collinear): the cusp needs harmonics falling
only as 1/k^2. The time weighting was +0.003 to +0.019 psi; the flow balance predicted it
within 25 % (kappa 0.0072-0.0074 rad/s per psi in every window of one design), and the
estimate was within 0.006 psi of the whole-pitch mean. For the motor that stopped
(56fd6f294dfb214f) the stall pressure a / kappa from the last 30 s before it stopped was
30.082 psi, the stopped loop 30.079 psi (29.931 and 29.928 psi with a halved step, where
it stopped at another angle); 6fd2eeba18786d5f, which stops at the cusp 20 s after its
window and relaxes there, 27.313 against 27.294 psi.

The error bound (``SubPitchEstimate.bound_psi``) is the sum of three terms: the largest
difference of the estimate from either half of the window to the whole (fit scatter,
the weighting's uncertainty), the difference of the estimate with the friction level
drifting linearly in time (taken at the window's end) to the constant one (a window not
yet settled), and WEIGHTING_UNCERTAINTY of the time weighting. Against the whole-pitch
mean of the four creeping runs above it covered the error in every window of 0.3 pitch
or more (30 windows of each length per run; 27 of 30 at 0.27 pitch), with bounds of
0.004-0.018 psi. It bounds the estimate of the run at hand, not how the label of a
design near its stall moves with the numerics (where the motor stops can).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import PSI, Z_PISTONS

SUB_PITCH_METHOD = ("kinematic-ripple fit of the friction level, time-weighted by the "
                    "linear flow balance (MODEL.md 4)")
"""How a neutral window of less than one motor pitch is estimated (``sub_pitch_neutral``)."""

PITCH_RAD = math.pi / Z_PISTONS
"""The motor's piston pitch [rad] (``ctq.MOTOR_PITCH_RAD``)."""

CUSP_EXCLUSION = 0.03
"""Fraction of a pitch on each side of a dead-centre crossing left out of the flow-balance
fit: the loop rings after the step of the creep speed there."""

WEIGHTING_UNCERTAINTY = 0.5
"""Fraction of the time weighting (the estimate minus the pitch-angle mean) counted into
the error bound: the flow balance predicted the weighting within 25 % (module docstring)."""

GRID = 4001
"""Points of the pitch grid the time-weighted mean is integrated on."""


@dataclass(frozen=True)
class SubPitchEstimate:
    """A sub-pitch neutral pressure: ``value_psi`` +- ``bound_psi``.

    Attributes
    ----------
    value_psi : float
        The neutral pressure [psi].
    bound_psi : float
        Its error bound [psi].
    angle_mean_psi : float
        The pitch-angle mean [psi].
    kappa_rad_s_psi : float
        Slope of the creep speed against dp [rad/(s psi)].
    stalls : bool
        Whether the flow balance stops the motor within a pitch.
    pitches : float
        Motor advance in the window [pitches].
    method : str
        SUB_PITCH_METHOD.
    """

    value_psi: float
    bound_psi: float
    angle_mean_psi: float
    """Pitch-angle mean C mean(1/k); ``value_psi`` minus it is the time weighting."""
    kappa_rad_s_psi: float
    """Slope of the creep speed against dp (flow balance)."""
    stalls: bool
    """The flow balance stops the motor within a pitch: ``value_psi`` is a / kappa."""
    pitches: float
    """Motor advance in the window [pitches]."""
    method: str = SUB_PITCH_METHOD


def revolution_means(t, theta_p, theta_m, dp):
    """Means of ``t``, ``theta_m`` and ``dp`` over each whole pump revolution of the samples
    (the pump's ripple averages out exactly; the last, partial revolution is dropped).

    Parameters
    ----------
    t : numpy.ndarray
        Times [s].
    theta_p, theta_m : numpy.ndarray
        Pump and motor shaft angles [rad].
    dp : numpy.ndarray
        |p1 - p2| [psi].

    Returns
    -------
    tuple of numpy.ndarray
        The means of t [s], theta_m [rad] and dp [psi], one per whole pump revolution.
    """
    k = np.floor(np.abs(theta_p - theta_p[0]) / (2.0 * math.pi)).astype(int)
    keep = k < k.max()
    k = k[keep]
    n = np.bincount(k)
    ok = n > 0
    return tuple((np.bincount(k, x[keep]) / np.maximum(n, 1))[ok] for x in (t, theta_m, dp))


def pitch_offset(theta_m, plate_index: float = 0.0):
    """phi [rad] in [-pitch/2, pitch/2): offset of the high-pressure piston set's centre
    from the kidney centre (``motor_plate_index``); +-pitch/2 where a piston crosses a
    dead centre.

    Parameters
    ----------
    theta_m : float or numpy.ndarray
        Motor angle [rad].
    plate_index : float
        The motor's valve-plate index [rad].

    Returns
    -------
    float or numpy.ndarray
        phi [rad].
    """
    x = np.asarray(theta_m) - plate_index
    return x - PITCH_RAD * np.floor(x / PITCH_RAD + 0.5)


def kinematic_ripple(theta_m, plate_index: float = 0.0):
    """k = cos(index + phi): the motor's torque per unit dp at angle ``theta_m`` relative to
    its largest value (the sum of cos(theta_i) over the pistons on one kidney is
    M cos(index + phi) with the same M for 4 and for 5 pistons).

    Parameters
    ----------
    theta_m : float or numpy.ndarray
        Motor angle [rad].
    plate_index : float
        The motor's valve-plate index [rad].

    Returns
    -------
    float or numpy.ndarray
        k in [cos(pi / 18), 1] for 9 pistons.

    Examples
    --------
    A piston set centred on its kidney (phi = 0) gives the largest torque per dp; half a
    pitch off it (pi / 18 = 10 deg) cos(10 deg) = 0.984808 of it: the 9-piston motor's
    kinematic torque ripple, 1 - cos(pi / 18) = 1.52 % of the peak:

    >>> round(float(kinematic_ripple(0.0)), 6), round(float(kinematic_ripple(PITCH_RAD / 2)), 6)
    (1.0, 0.984808)
    """
    return np.cos(plate_index + pitch_offset(theta_m, plate_index))


def mean_inverse_ripple(plate_index: float = 0.0) -> float:
    """Mean of 1 / k over a pitch: (1/p) [ln(sec x + tan x)] from index - p/2 to index + p/2.

    Parameters
    ----------
    plate_index : float
        The motor's valve-plate index [rad].

    Returns
    -------
    float
        mean(1 / k) over a pitch [-].

    Examples
    --------
    >>> round(mean_inverse_ripple(), 6)       # +0.51 % over the least dp of the pitch
    1.005116
    """
    f = lambda x: math.log(1.0 / math.cos(x) + math.tan(x))  # noqa: E731
    return (f(plate_index + PITCH_RAD / 2) - f(plate_index - PITCH_RAD / 2)) / PITCH_RAD


def friction_level(theta_m, dp, plate_index: float = 0.0, t=None) -> tuple[float, float]:
    """C of dp = C / k(theta_m), least squares; with ``t``, C = c0 + c1 (t - t[-1]) (a
    friction level still drifting) and C at the last sample. Returns (C, rms residual).

    Parameters
    ----------
    theta_m : numpy.ndarray
        Motor angle [rad].
    dp : numpy.ndarray
        |p1 - p2| [psi].
    plate_index : float
        The motor's valve-plate index [rad].
    t : numpy.ndarray, optional
        Times [s]: fit a drifting level.

    Returns
    -------
    level : float
        C [psi].
    rms : float
        The rms residual [psi].
    """
    s = 1.0 / kinematic_ripple(theta_m, plate_index)
    cols = [s] if t is None else [s, s * (np.asarray(t) - t[-1])]
    x = np.column_stack(cols)
    c, *_ = np.linalg.lstsq(x, dp, rcond=None)
    return float(c[0]), float(np.sqrt(np.mean((dp - x @ c) ** 2)))


def flow_balance(t, theta_m, dp, plate_index: float = 0.0) -> tuple[float, float]:
    """(a, kappa) of the creep speed omega = a - kappa dp [rad/s, dp in psi], least squares
    over the samples, with a step in a where a piston crosses a dead centre (the creep
    speed jumps there) and CUSP_EXCLUSION of a pitch around it left out; ``a`` is averaged
    over the samples. kappa >= 0 (leakage grows with dp).

    Parameters
    ----------
    t : numpy.ndarray
        Times [s].
    theta_m : numpy.ndarray
        Motor angle [rad].
    dp : numpy.ndarray
        |p1 - p2| [psi].
    plate_index : float
        The motor's valve-plate index [rad].

    Returns
    -------
    a : float
        The creep speed at dp = 0 [rad/s].
    kappa : float
        Its slope [rad/(s psi)], >= 0.
    """
    sense = 1.0 if theta_m[-1] >= theta_m[0] else -1.0
    omega = sense * np.gradient(theta_m, t)
    u = sense * (np.asarray(theta_m) - plate_index - PITCH_RAD / 2) / PITCH_RAD
    crossed = np.floor(u) - math.floor(u[0])
    far = np.abs(u - np.round(u)) > CUSP_EXCLUSION
    cols = [np.ones_like(dp), -dp] + [(crossed == j).astype(float)
                                      for j in range(1, int(crossed.max()) + 1)]
    x = np.column_stack(cols)
    if far.sum() < x.shape[1] + 2:
        far = np.ones_like(far)
    c, *_ = np.linalg.lstsq(x[far], omega[far], rcond=None)
    kappa = max(float(c[1]), 0.0)
    a = float(np.mean(omega + kappa * dp))
    return a, kappa


def time_weighted_pitch_mean(level: float, a: float, kappa: float,
                             plate_index: float = 0.0) -> tuple[float, bool]:
    """Time mean of dp = level / k over one pitch with the creep speed a - kappa dp; if that
    speed reaches zero within the pitch the motor stalls at dp = a / kappa. Returns
    (mean [psi], stalls), bounded by the least and the largest dp of the pitch.

    Parameters
    ----------
    level : float
        The friction level C [psi].
    a : float
        Creep speed at dp = 0 [rad/s].
    kappa : float
        Its slope [rad/(s psi)].
    plate_index : float
        The motor's valve-plate index [rad].

    Returns
    -------
    mean : float
        The time mean of dp [psi].
    stalls : bool
        Whether the motor stops within the pitch.

    Examples
    --------
    A flow balance with no speed left anywhere (a <= 0 with kappa = 0, a fit over a motor
    at rest) stalls at the least dp of the pitch (it once divided by zero):

    >>> v, stalls = time_weighted_pitch_mean(30.0, -1e-6, 0.0)
    >>> round(v, 6), stalls
    (30.0, True)
    """
    phi = (np.arange(GRID) + 0.5) / GRID * PITCH_RAD - PITCH_RAD / 2
    dp = level / np.cos(plate_index + phi)
    omega = a - kappa * dp
    if omega.min() <= 0.0:
        # with kappa = 0 the fitted speed is a <= 0 all along the pitch: the limit of
        # a / kappa for kappa -> 0+ is below every dp, so it stalls at the least one
        stall = a / kappa if kappa > 0.0 else -math.inf
        return float(np.clip(stall, dp.min(), dp.max())), True
    return float(np.sum(dp / omega) / np.sum(1.0 / omega)), False


def _estimate(t, theta_m, dp, plate_index, drift=False):
    level, _ = friction_level(theta_m, dp, plate_index, t if drift else None)
    a, kappa = flow_balance(t, theta_m, dp, plate_index)
    value, stalls = time_weighted_pitch_mean(level, a, kappa, plate_index)
    return value, level, kappa, stalls


def sub_pitch_neutral(t, theta_p, theta_m, dp_psi, t_start: float, t_end: float,
                      plate_index: float = 0.0) -> SubPitchEstimate:
    """Neutral pressure [psi] of a motor creeping by less than a pitch over [t_start, t_end],
    the pitch-periodic part removed (MODEL.md 4; method in the module docstring), with
    its error bound.

    Parameters
    ----------
    t : numpy.ndarray
        Times [s].
    theta_p, theta_m : numpy.ndarray
        Pump and motor shaft angles [rad].
    dp_psi : numpy.ndarray
        |p1 - p2| [psi].
    t_start, t_end : float
        The window [s].
    plate_index : float
        The motor's valve-plate index [rad].

    Returns
    -------
    SubPitchEstimate
        The estimate and its bound.

    Examples
    --------
    Synthetic creep at a steady speed: friction level 30 psi (pitch mean of dp
    30.1535 psi) drifting by 0.01 psi over 30 s, the motor turning 0.6 of a pitch
    across the least dp of the pitch, a pump ripple of 0.3 psi at 25 rev/s. The plain
    window mean misses the pitch mean by 0.1 psi, the estimate by less than its bound:

    >>> t = np.arange(0.0, 30.0, 2e-4)
    >>> thm, thp = -0.1 + 0.007 * t, 2 * np.pi * 25.0 * t
    >>> dp = (30.0 + 0.01 * (t / 30 - 0.5)) / kinematic_ripple(thm) + 0.3 * np.sin(9 * thp)
    >>> round(30.0 * mean_inverse_ripple(), 4), round(float(np.mean(dp)) - 30.1535, 3)
    (30.1535, -0.098)
    >>> e = sub_pitch_neutral(t, thp, thm, dp, 0.0, 30.0)
    >>> round(e.pitches, 2), abs(e.value_psi - 30.1535) < e.bound_psi < 0.01, e.stalls
    (0.6, True, False)
    """
    t = np.asarray(t)
    m = (t >= t_start) & (t <= t_end)
    tt, th, y = revolution_means(t[m], np.asarray(theta_p)[m], np.asarray(theta_m)[m],
                                 np.asarray(dp_psi)[m])
    value, level, kappa, stalls = _estimate(tt, th, y, plate_index)
    mid = 0.5 * (tt[0] + tt[-1])
    halves = [_estimate(tt[s], th[s], y[s], plate_index)[0]
              for s in (tt <= mid, tt > mid)]
    drifting = _estimate(tt, th, y, plate_index, drift=True)[0]
    angle_mean = level * mean_inverse_ripple(plate_index)
    bound = (max(abs(h - value) for h in halves) + abs(drifting - value)
             + WEIGHTING_UNCERTAINTY * abs(value - angle_mean))
    return SubPitchEstimate(value_psi=value, bound_psi=float(bound),
                            angle_mean_psi=angle_mean,
                            kappa_rad_s_psi=kappa, stalls=stalls,
                            pitches=float(abs(th[-1] - th[0]) / PITCH_RAD))


def sub_pitch_neutral_of(signals, t_start: float, t_end: float,
                         plate_index: float = 0.0) -> SubPitchEstimate:
    """``sub_pitch_neutral`` of a run's signals (|p1 - p2| in bar, angles in rad).

    Parameters
    ----------
    signals : pandas.DataFrame
        The run's signals.
    t_start, t_end : float
        The window [s].
    plate_index : float
        The motor's valve-plate index [rad].

    Returns
    -------
    SubPitchEstimate
        The estimate and its bound.
    """
    dp = np.abs(signals["p1_bar"].values - signals["p2_bar"].values) * 1e5 / PSI
    return sub_pitch_neutral(signals.index.values, signals["theta_p_rad"].values,
                             signals["theta_m_rad"].values, dp, t_start, t_end, plate_index)
