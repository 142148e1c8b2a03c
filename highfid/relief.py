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
    """Relief flow [m^3/s] and dQ/d(dp) for a pressure over the reference ``dp`` [Pa]."""
    r, dr = closing_ramp(dp - p_crack, w)
    return gradient * r, gradient * dr
