"""The orifice law (paper eq 3), made smooth through zero pressure drop.

Turbulent orifice, eq (3):  Q = sign(dp) * Cd * A * sqrt(2 |dp| / rho).
Its conductance dQ/d(dp) is infinite at dp = 0, which no Newton iteration survives. We
use the common regularisation

    Q = Cd * A * sqrt(2 / rho) * dp / (dp^2 + dp_t^2)^(1/4),

equal to eq (3) for |dp| >> dp_t and laminar (linear in dp) below the transition
pressure ``dp_t`` (set from a critical Reynolds number, see ``params``).
"""
import math

from numba import njit

from ._jit import JIT


@njit(**JIT)
def orifice_flow(area, dp, cq, dp_t):
    """Flow [m^3/s] through an orifice and its derivatives.

    Parameters
    ----------
    area : float
        Flow area [m^2].
    dp : float
        Pressure drop, upstream minus downstream [Pa].
    cq : float
        Cd sqrt(2 / rho) [m^1.5 kg^-0.5].
    dp_t : float
        Laminar transition pressure [Pa].

    Returns
    -------
    q : float
        Flow [m^3/s], eq (3) A cq dp / (dp^2 + dp_t^2)^(1/4).
    dq_ddp : float
        dQ/d(dp) [m^3/(s Pa)].
    k : float
        dQ/d(area) [m/s].

    Examples
    --------
    With Cd = 0.7, rho = 870 kg/m^3, A = 1 mm^2, dp = 100 bar (>> dp_t) eq (3) gives
    0.7e-6 * sqrt(2e7 / 870) = 1.0613e-4 m^3/s:

    >>> round(orifice_flow(1e-6, 1e7, 0.7 * (2 / 870) ** 0.5, 1e3)[0] * 1e4, 4)
    1.0613
    """
    s = dp * dp + dp_t * dp_t
    r = math.sqrt(math.sqrt(s))
    k = cq * dp / r
    q = area * k
    dq = area * cq * (0.5 * dp * dp + dp_t * dp_t) / (s * r)
    return q, dq, k
