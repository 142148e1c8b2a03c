"""Shuttle / loop-flushing valve (MODEL.md 2.7, paper table 3: shifts at 10 bar).

The shuttle spool is pushed by the two side pressures against centring springs; once
the difference exceeds the shift pressure (over a band, the spring gradient) it
connects the low side to case through the flushing orifice, so hot oil leaves the loop
and the charge pump replaces it. Spool position is taken as algebraic (its dynamics are
far faster than the loop's).
"""
from numba import njit

from ._jit import JIT

from .orifice import orifice_flow
from .smooth import closing_clamp01


@njit(**JIT)
def flushing_flow(p_high, p_low, p_case, p_shift, band, area_max, cq, dp_t, w):
    """Flow [m^3/s] from the low side to case while ``p_high - p_low`` exceeds the shift.

    Returns (Q, dQ/dp_high, dQ/dp_low); p_high / p_low are the two sides as seen by one
    half of the spool (call it once for each direction). Shut below the shift pressure;
    ``w`` blends the corners (fraction of ``band``).

    Parameters
    ----------
    p_high, p_low : float
        The two sides of the loop as one half of the shuttle spool sees them [Pa].
    p_case : float
        Case pressure [Pa], where the flushing flow goes.
    p_shift : float
        Pressure difference [Pa] at which the spool starts to shift.
    band : float
        Pressure rise [Pa] from the shift to full opening.
    area_max : float
        Full flow area [m^2].
    cq : float
        Flow coefficient Cd sqrt(2 / rho) [m^1.5 kg^-0.5].
    dp_t : float
        Laminar transition pressure [Pa].
    w : float
        Corner blend, a fraction of ``band``.

    Returns
    -------
    q : float
        Flow [m^3/s] from the low side to case.
    dq_dp_high, dq_dp_low : float
        Its derivatives [m^3/(s Pa)].
    """
    s, ds = closing_clamp01((p_high - p_low - p_shift) / band, w)
    q, dq, k = orifice_flow(area_max * s, p_low - p_case, cq, dp_t)
    dq_ds = k * area_max * ds / band
    return q, dq_ds, dq - dq_ds
