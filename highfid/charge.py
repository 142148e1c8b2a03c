"""Charge circuit: charge pump and charge relief (MODEL.md 2.5, paper table 3).

The charge pump (13.8 cc/rev) sits on the main pump shaft and is a flow source
(paper 2.3: "charge pump is modelled as constant flow source"): Q = D_c omega_p / (2 pi).
The charge relief to case cracks at 16 bar over case and opens with a linear
pressure-flow gradient, smoothed at the cracking point (``relief``).
"""
import math

from numba import njit

from ._jit import JIT


@njit(**JIT)
def charge_pump_flow(displacement, omega_p):
    """Charge pump delivery [m^3/s]: displacement [m^3/rev] times shaft speed [rad/s] / 2 pi."""
    return displacement * abs(omega_p) / (2.0 * math.pi)
