"""The motor torque over a revolution as the reduced ripple weighs it (MODEL.md 6,
paper eq 22, 30-31): the pump's pulsation laid over the motor's at a relative phase
(``phase_series``), the torque's peak-to-peak at one phase (``beat_ripple``), and the
weights that take the ripple apart into its parts (``RIPPLE_PARTS``, ``ripple_weights``).
``ripple.ripple_kernel`` solves the chambers and the low side once and calls these."""
from __future__ import annotations


import numpy as np
from numba import njit


@njit(cache=True)
def phase_series(motor, pump, ratio, j, n_phase, z, out):
    """One motor revolution of a quantity with a motor-locked and a pump-locked part:
    out[i] = motor[i mod m] + pump(ratio i + j m / n_phase), the pump's part linearly
    interpolated (the pump turns ``ratio`` times as fast; ``j`` of ``n_phase`` sets
    their relative phase).

    Parameters
    ----------
    motor, pump : numpy.ndarray, shape (m,)
        The parts over one pitch of each machine (any unit, the same).
    ratio : float
        Pump angle per motor angle [-].
    j, n_phase : int
        The relative phase, j / n_phase of a pitch.
    z : int
        Number of pistons (the revolution is z pitches).
    out : numpy.ndarray, shape (m * z,)
        Filled with the sum over the revolution.

    Returns
    -------
    None
        The result is written into ``out``.
    """
    m = motor.size
    x = j * m / n_phase                  # pump sample index, advancing by ratio
    i = 0
    for k in range(m * z):
        i0 = int(x)
        w = x - i0
        i1 = i0 + 1 if i0 + 1 < m else 0
        out[k] = motor[i] + pump[i0] * (1.0 - w) + pump[i1] * w
        x += ratio
        while x >= m:
            x -= m
        i += 1
        if i == m:
            i = 0


@njit(cache=True)
def beat_ripple(torque, sens, high, low, drag, k_line, k_motor, k_low):
    """Peak-to-peak over mean of the motor torque over one revolution [-] at one
    relative phase of the pump.

    torque: the motor's torque over one of its pitches [N m]; sens: its sensitivity to
    the high side's pressure [m^3]; drag: the slipper drag [N m], which the shaft's mean
    torque loses (paper eq 24-25: it is steady at a steady speed); high / low: the high side's pulsation over the
    revolution and the low side's over a pitch [Pa] (``phase_series``, ``low_side.low_side_pulsation``). The
    pistons over the low kidney turn the other way than those over the high one (their
    torque arms sum to minus the high side's: the nine arms of eq 22 sum to zero), so
    T = mean + k_motor (torque - mean) + sens (k_line high - k_low low); the reduced model
    has k_low = 1 (``RIPPLE_PARTS`` sets the weights to zero to take the parts apart).

    Parameters
    ----------
    torque : numpy.ndarray, shape (m,)
        The motor's torque over one of its pitches [N m].
    sens : numpy.ndarray, shape (m,)
        Its sensitivity to the high-side pressure [m^3] (torque per Pa).
    high : numpy.ndarray, shape (m * z,)
        The pulsation of the high side over a motor revolution [Pa].
    low : numpy.ndarray, shape (m,)
        The pulsation of the low side over one pitch [Pa] (it repeats every pitch:
        ``low_side.low_side_pulsation``).
    drag : float
        The slipper drag on the shaft [N m], Z R c omega_m (paper eq 24-25).
    k_line : float
        Weight of the high side's pulsation [-] (fitted, ``surrogate.rom``).
    k_motor : float
        Factor on the motor's own ripple [-] (fitted).
    k_low : float
        Weight of the low side's pulsation [-] (1 in the reduced model, no fitted
        coefficient).

    Returns
    -------
    float
        Peak-to-peak of the torque over its mean less the drag [-].
    """
    m = torque.size
    mean = torque.mean()
    lo, hi = 1e300, -1e300
    i = 0
    for k in range(high.size):
        t = mean + k_motor * (torque[i] - mean) + sens[i] * (k_line * high[k] - k_low * low[i])
        lo = min(lo, t)
        hi = max(hi, t)
        i += 1
        if i == m:
            i = 0
    return (hi - lo) / abs(mean - drag)


RIPPLE_PARTS = ("motor_ripple_pct", "line_ripple_pct")
"""The parts of the reduced ripple that ``ripple_weights`` takes apart, by name: the
motor's own torque ripple alone (the chambers at the loop's mean pressures) and the
lines' alone (the high and low sides' pulsation on the motor's torque sensitivity)."""


def ripple_weights(k_line: float, k_motor: float, parts: bool = False) -> np.ndarray:
    """``ripple_kernel``'s weights: the reduced model's ripple, (k_line, k_motor, 1), and
    with ``parts`` its ``RIPPLE_PARTS``, (0, k_motor, 0) and (k_line, 0, 1).

    Parameters
    ----------
    k_line, k_motor : float
        The fitted coefficients (``beat_ripple``) [-].
    parts : bool
        Append the rows of the parts.

    Returns
    -------
    numpy.ndarray, shape (1, 3) or (3, 3)
        Rows (k_line, k_motor, k_low) [-].

    Examples
    --------
    >>> ripple_weights(1.1, 1.2, parts=True)
    array([[1.1, 1.2, 1. ],
           [0. , 1.2, 0. ],
           [1.1, 0. , 1. ]])
    """
    rows = [(k_line, k_motor, 1.0)]
    if parts:
        rows += [(0.0, k_motor, 0.0), (k_line, 0.0, 1.0)]
    return np.array(rows, float)
