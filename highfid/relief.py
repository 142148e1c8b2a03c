"""Pressure relief valves with a pressure-flow gradient (MODEL.md 2.5-2.6).

A direct-acting relief valve is closed below its cracking pressure and then passes a
flow that grows with the overpressure along its characteristic, here linear with the
gradient ``k`` [m^3/(s Pa)] (not an ideal clamp):

    Q = k * max(p_in - p_ref - p_crack, 0),

blended over ``w`` Pa above the cracking point (shut below it). Used for the charge relief (to case) and
for the two IPOR high-pressure reliefs, which vent the high side into the other side.
"""
from numba import njit

from ._jit import JIT

from .smooth import closing_ramp


@njit(**JIT)
def relief_flow(dp, p_crack, gradient, w):
    """Relief flow [m^3/s] and dQ/d(dp) for a pressure over the reference ``dp`` [Pa].

    Parameters
    ----------
    dp : float
        Pressure over the valve's reference [Pa].
    p_crack : float
        Cracking pressure [Pa].
    gradient : float
        Flow gradient above cracking [m^3/(s Pa)].
    w : float
        Width of the blended corner at cracking [Pa] (``smooth.closing_ramp``).

    Returns
    -------
    q : float
        The relief flow [m^3/s].
    dq_ddp : float
        Its derivative [m^3/(s Pa)].

    Examples
    --------
    20 bar over a 200 bar cracking pressure (past the 2 w corner) at 1 l/min per bar
    (1e-3 / 60 m^3/s per 1e5 Pa) passes 20 l/min, 20e-3 / 60 = 3.3333e-4 m^3/s:

    >>> round(relief_flow(220e5, 200e5, 1e-3 / 60 / 1e5, 1e4)[0] * 1e4, 4)
    3.3333
    """
    r, dr = closing_ramp(dp - p_crack, w)
    return gradient * r, gradient * dr
