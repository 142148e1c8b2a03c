"""CTQ extraction (MODEL.md section 4): neutral pressures, starting torque, torque ripple.

Every model of the project predicts these four numbers under these definitions:

* ``neutral_pressure_fn_psi`` / ``neutral_pressure_rn_psi``: mean of |p1 - p2| over
  whole pump-shaft revolutions of the settled neutral window at the end of the
  forward- / reverse-to-neutral run.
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

import math
import time

import numpy as np
import pandas as pd

from . import scenarios as S
from .params import PSI, Params
from .simulate import SimulationError, SolverSettings, simulate

CTQ_NAMES = ("neutral_pressure_fn_psi", "neutral_pressure_rn_psi", "starting_torque_nm",
             "torque_ripple_pct")
SETTLE_TOL = 0.01
"""Largest relative change of a CTQ when its window is doubled (MODEL.md 4: under 1%)."""


class NotSettledError(SimulationError):
    """A CTQ window that has not settled: doubling it moves the value by more than 1%."""


def whole_revolutions(t: np.ndarray, theta: np.ndarray, t_start: float, t_end: float):
    """Mask of the samples in the longest span ending at ``t_end`` that starts at or after
    ``t_start`` and covers a whole number (>= 1) of revolutions of ``theta`` [rad]."""
    t = np.asarray(t)
    theta = np.asarray(theta)
    th_end = np.interp(t_end, t, theta)
    th_start = np.interp(t_start, t, theta)
    turns = math.floor(abs(th_end - th_start) / (2.0 * math.pi))
    if turns < 1:
        raise NotSettledError(f"window {t_start:.3f}-{t_end:.3f} s holds less than one "
                              "revolution")
    target = th_end - math.copysign(turns * 2.0 * math.pi, th_end - th_start)
    # theta is monotonic over the window (constant speed sign)
    seg = (t >= t_start) & (t <= t_end)
    ts, ths = t[seg], theta[seg]
    order = np.argsort(ths)
    t0 = float(np.interp(target, ths[order], ts[order]))
    return (t >= t0) & (t <= t_end)


def neutral_pressure_psi(signals: pd.DataFrame, t_start: float, t_end: float) -> float:
    """Mean |p1 - p2| [psi] over whole pump revolutions of [t_start, t_end]."""
    m = whole_revolutions(signals.index.values, signals["theta_p_rad"].values, t_start, t_end)
    dp_bar = (signals["p1_bar"].values - signals["p2_bar"].values)[m]
    return float(np.mean(np.abs(dp_bar)) * 1e5 / PSI)


def torque_ripple_pct(signals: pd.DataFrame, t_start: float, t_end: float) -> float:
    """Motor torque peak-to-peak over |mean| [%], over whole motor revolutions.

    The peak-to-peak is taken within each whole motor revolution of the window and
    averaged over them, then divided by the mean torque of the window. (A single
    peak-to-peak over many revolutions would be the extreme of the beat between the
    pump's and the motor's ripple, a statistic that never settles.)
    """
    t = signals.index.values
    th = signals["theta_m_rad"].values
    m = whole_revolutions(t, th, t_start, t_end)
    tq = signals["motor_torque_nm"].values[m]
    rev = np.floor(np.abs(th[m] - th[m][0]) / (2.0 * math.pi) + 1e-9).astype(int)
    n_rev = int(rev.max())
    pp = [np.ptp(tq[rev == k]) for k in range(max(n_rev, 1))]
    return float(np.mean(pp) / abs(tq.mean()) * 100.0)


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


def settled_value(fn, signals, t_start: float, t_end: float, name: str, strict: bool):
    """``fn`` over the window and over the doubled window; guard the difference."""
    v1 = fn(signals, t_start, t_end)
    v2 = fn(signals, t_end - 2.0 * (t_end - t_start), t_end)
    ok = abs(v1 - v2) <= SETTLE_TOL * max(abs(v1), 1e-12)
    if not ok and strict:
        raise NotSettledError(f"{name} has not settled: {v1:.4g} over the window, {v2:.4g} "
                              f"over the doubled window (limit {SETTLE_TOL:.0%})")
    return v1, ok


SETTLE_TRIES = (1.0, 2.5, 6.0)
"""Multiples of NEUTRAL_SETTLE_S tried in turn until a neutral window has settled."""


def settled_neutral(params: Params, direction: int, settings=None, strict: bool = True):
    """Neutral pressure [psi] of one direction, the run lengthened until it has settled.

    Returns (value, settled, result). The neutral phase is run for NEUTRAL_SETTLE_S and,
    while doubling the window still moves the value by more than 1%, for longer
    (SETTLE_TRIES); a run that never settles raises ``NotSettledError`` (``strict``) or
    comes back flagged.
    """
    name = "neutral_pressure_fn_psi" if direction > 0 else "neutral_pressure_rn_psi"
    for k, mult in enumerate(SETTLE_TRIES):
        sc = S.to_neutral(params, direction, settle_s=S.NEUTRAL_SETTLE_S * mult)
        res = simulate(params, sc, settings)
        a, b = sc.meta["neutral_window"]
        last = k == len(SETTLE_TRIES) - 1
        try:
            value, ok = settled_value(neutral_pressure_psi, res.signals, a, b, name, strict=True)
            return value, ok, res
        except NotSettledError:
            if last:
                if strict:
                    raise
                value, ok = settled_value(neutral_pressure_psi, res.signals, a, b, name,
                                          strict=False)
                return value, ok, res


def settled_ripple(params: Params, settings=None, strict: bool = True):
    """Torque ripple [%] from a longer steady loaded run, for designs whose loaded phase
    of the forward run has not settled: a slowly decaying line/flywheel oscillation, or
    a beat of pump and motor ripple that a short window averages poorly. Run and window
    grow together (SETTLE_TRIES). Returns (value, settled)."""
    for mult in SETTLE_TRIES[1:]:
        sc = S.ripple(params, loaded_s=S.LOADED_END_S * mult,
                      window_s=S.RIPPLE_WINDOW_S * mult)
        res = simulate(params, sc, settings)
        a, b = sc.meta["ripple_window"]
        value, ok = settled_value(torque_ripple_pct, res.signals, a, b, "torque_ripple_pct",
                                  strict=False)
        if ok:
            return value, ok
    if strict:
        raise NotSettledError(f"torque_ripple_pct has not settled after a "
                              f"{S.LOADED_END_S * SETTLE_TRIES[-1]:.1f} s loaded run")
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
    False, which adds ``<ctq>_settled`` flags instead).
    """
    t0 = time.perf_counter()
    out: dict = {}
    flags: dict = {}
    fn_v, fn_ok, fn_res = settled_neutral(params, 1, settings, strict)
    out["neutral_pressure_fn_psi"], flags["neutral_pressure_fn_psi"] = fn_v, fn_ok
    a, b = fn_res.scenario.meta["ripple_window"]
    rip, ok = settled_value(torque_ripple_pct, fn_res.signals, a, b, "torque_ripple_pct",
                            strict=False)
    if not ok:
        rip, ok = settled_ripple(params, settings, strict)
    out["torque_ripple_pct"], flags["torque_ripple_pct"] = rip, ok
    rn_v, rn_ok, _ = settled_neutral(params, -1, settings, strict)
    out["neutral_pressure_rn_psi"], flags["neutral_pressure_rn_psi"] = rn_v, rn_ok
    st = simulate(params, S.start_from_rest(params), settings).signals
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
    result["wall_s"] = time.perf_counter() - t0
    return result
