"""The scenario runs of the CTQs: the start from rest ended once its peak has passed, the
ripple window at the ripple's tolerance, the neutral phase at the formulation's neutral
settings. They return ``simulate.Result``s; the numbers are taken from them by
``ctq_estimators`` and guarded by ``settling``.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import scenarios as S
from .params import RPM, Params
from .simulate import SolverSettings, extend, simulate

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
    end (START_RUN_S).

    Parameters
    ----------
    params : Params
        The design.
    settings : SolverSettings, optional
        The solver settings (default ``SolverSettings()``).

    Returns
    -------
    Result
        The start run, from rest to its end (at most START_RUN_S).
    """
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


RIPPLE_LTE_FACTOR = 1.0 / 3.0
"""Factor on the chamber pressures' local-error tolerance inside the ripple window.

The ripple is a peak-to-peak of the torque, set by the chamber pressures through the
port transitions: at the run's tolerance (``SolverSettings.lte_pressure_chamber``, 0.3
bar) halving the step and tolerances moves it by 0.4 %, at a third of it by 0.1 %. The
tighter tolerance is spent only where the CTQ is taken (a fifth more steps over the
window), not over the whole run."""


def ripple_settings(settings: SolverSettings | None) -> SolverSettings:
    """``settings`` with the chamber tolerance of the ripple window (RIPPLE_LTE_FACTOR).

    Parameters
    ----------
    settings : SolverSettings or None
        The run's settings (None: the defaults).

    Returns
    -------
    SolverSettings
        ``settings`` with ``lte_pressure_chamber`` [Pa] times RIPPLE_LTE_FACTOR.
    """
    s = settings or SolverSettings()
    return dataclasses.replace(s, lte_pressure_chamber=s.lte_pressure_chamber
                               * RIPPLE_LTE_FACTOR)


def run_with_ripple_window(params: Params, scenario, settings=None):
    """Run ``scenario`` with the ripple window (``meta['ripple_window']``) integrated at
    the ripple's tolerance (``ripple_settings``) and the rest at ``settings``.

    Parameters
    ----------
    params : Params
        The design.
    scenario : Scenario
        A scenario with ``meta['ripple_window']`` (start, end) [s].
    settings : SolverSettings, optional
        The settings outside the ripple window.

    Returns
    -------
    Result
        The run to ``scenario.t_end``.
    """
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
    the formulation's largest step). A reference formulation runs it in one piece.

    Parameters
    ----------
    res : Result
        A run of ``scenario`` up to some time before its end.
    scenario : Scenario
        A to-neutral scenario (``meta['neutral_start']`` [s], where the neutral phase starts).
    settings : SolverSettings, optional
        The settings before the neutral phase.

    Returns
    -------
    Result
        ``res`` continued to ``scenario.t_end``.
    """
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
    (``extend_to_neutral``).

    Parameters
    ----------
    params : Params
        The design.
    scenario : Scenario
        A to-neutral scenario (``scenarios.to_neutral``).
    settings : SolverSettings, optional
        The run's settings (default ``SolverSettings()``).
    ripple : bool
        Integrate the ripple window at the ripple's tolerance too.

    Returns
    -------
    Result
        The whole run.
    """
    if ripple:
        return run_with_ripple_window(params, scenario, settings)
    s = settings or SolverSettings()
    end = scenario.t_end if s.neutral() is s else scenario.meta["neutral_start"]
    res = simulate(params, dataclasses.replace(scenario, t_end=end), settings)
    return extend_to_neutral(res, scenario, s)
