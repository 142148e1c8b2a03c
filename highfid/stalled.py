"""The neutral pressure of a stalled motor: the mean of its two piston-set levels.

A motor that stands still at neutral holds the loop where the pump's residual flow leaks
away (MODEL.md 4; its friction holds any torque below breakaway). The leakage that
balances it runs through the motor pistons that face the high-pressure kidney: 5 of the
9, or 4. The set changes each time a piston crosses a dead centre, at the pitch offset
+-pitch/2 (``pitch_fit.pitch_offset``, pitch = pi / z), and alternates between the two
sizes. So the settled pressure of a stalled motor is a step function of the angle at
which it stopped: two levels, each held over half of every 2 pi / z of shaft angle
(odd z puts the two dead-centre crossings half a spacing apart). Measured on design
c4197e35cd46c666 of a 1000-design set (700 rpm, null offset and plate index at their
bounds): 21.884 and 22.370 psi, sixteen stop angles over 2 pi / z, every one within
0.001 psi of its level; the same from the forward and the reverse destroke.

Where the motor stops is history: the pressure it was loaded to before the destroke,
the smoothing scales. With the stop angle as label, ``hst dataset repeat`` moved such
neutral pressures by the full step between the levels (up to 0.49 psi). The label of a
stalled design is the mean over a uniformly distributed stop angle: the mean of the two
levels. Each level is measured from the settled stalled state with the motor shaft
turned to the middle of its half (pitch offset 0, one of each parity: the farthest from
both crossings), settled for STALLED_SETTLE_S, over a window of STALLED_WINDOW_S with
the doubled-window guard (``ctq.settled_value``).
"""
from __future__ import annotations

import dataclasses
import math

from . import layout as L
from .pitch_fit import PITCH_RAD
from .simulate import Result, extend

STALLED_SETTLE_S = 0.5
"""Settling [s] of the loop after the motor is turned to a level's angle (measured: the
mean over the next 0.5 s is within 0.001 psi of the level, over the first 0.5 s within
0.07 psi; the pump revolution is 33-86 ms)."""

STALLED_WINDOW_S = 0.5
"""Window [s] of each level (the guard doubles it, back into the settling time)."""


def level_angles(theta_m: float, plate_index: float = 0.0) -> tuple[float, float]:
    """The two motor angles [rad] next to ``theta_m`` where the high-pressure piston set
    is centred on its kidney, one with each set size: plate_index + 2 n pitch and
    plate_index + (2 n + 1) pitch.

    Parameters
    ----------
    theta_m : float
        The motor's stop angle [rad].
    plate_index : float
        Its valve-plate index [rad].

    Returns
    -------
    tuple of float
        The two angles [rad].
    """
    n = math.floor((theta_m - plate_index) / (2.0 * PITCH_RAD))
    a = plate_index + 2.0 * n * PITCH_RAD
    return a, a + PITCH_RAD


def turned_to(result: Result, theta_m: float) -> Result:
    """``result`` reduced to its last state with the motor shaft at ``theta_m`` [rad] and
    at rest (the state a restart from there needs; ``simulate.extend`` continues it).

    Parameters
    ----------
    result : Result
        A run with its states.
    theta_m : float
        The motor angle [rad].

    Returns
    -------
    Result
        One sample: the last state turned and at rest.
    """
    y = result.states[-1].copy()
    y[L.THM] = theta_m
    y[L.WM] = 0.0
    return dataclasses.replace(result, signals=result.signals.iloc[-1:], states=y[None, :])


def level_run(result: Result, theta_m: float, settings=None) -> Result:
    """The neutral state of ``result`` continued with the motor turned to ``theta_m``, over
    STALLED_SETTLE_S plus the doubled STALLED_WINDOW_S.

    Parameters
    ----------
    result : Result
        The settled neutral run of a stalled motor.
    theta_m : float
        The motor angle [rad] (``level_angles``).
    settings : SolverSettings, optional
        The settings of the continuation.

    Returns
    -------
    Result
        The run from the turned state.
    """
    sc = result.scenario
    longer = dataclasses.replace(sc, t_end=sc.t_end + STALLED_SETTLE_S
                                 + 2.0 * STALLED_WINDOW_S)
    return extend(turned_to(result, theta_m), longer, settings)


def level_window(run: Result) -> tuple[float, float]:
    """The window (start, end) [s] of a level run (``level_run``).

    Parameters
    ----------
    run : Result
        A level run.

    Returns
    -------
    tuple of float
        (start, end) [s].
    """
    end = run.scenario.t_end
    return end - STALLED_WINDOW_S, end
