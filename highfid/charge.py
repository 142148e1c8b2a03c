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
    """Charge pump delivery [m^3/s]: displacement [m^3/rev] times shaft speed [rad/s] / 2 pi.

    Parameters
    ----------
    displacement : float
        Charge pump displacement [m^3/rev].
    omega_p : float
        Pump shaft speed [rad/s]; its sign does not matter.

    Returns
    -------
    float
        The delivery [m^3/s].

    Examples
    --------
    10 cm^3/rev at 1000 rpm (104.72 rad/s): 1000 / 60 = 16.667 rev/s, so
    1e-5 m^3/rev * 16.667 rev/s = 1.6667e-4 m^3/s (10 l/min):

    >>> round(charge_pump_flow(10e-6, 1000 * 2 * math.pi / 60) * 1e4, 4)
    1.6667
    """
    return displacement * abs(omega_p) / (2.0 * math.pi)
