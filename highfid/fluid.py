"""Fluid properties: mineral oil with entrained air (MODEL.md section 2.8 and 3).

The effective bulk modulus of a liquid carrying a volume fraction ``eps0`` of free air
at atmospheric pressure ``p0`` follows from the volumes of the two phases, the air
compressed isothermally (``V_g ~ 1/p``) and the liquid with its own modulus ``B_l``:

    phi_g = g / (g + (1 - eps0)),  g = eps0 * p0 / p
    1 / B_eff = (1 - phi_g) / B_l + phi_g / p

(the standard two-phase mixture law, e.g. Merritt, Hydraulic Control Systems, 1967,
sec. 2.6; the liquid's own volume change is neglected in ``phi_g``, a 1e-3 effect). As
``p -> 0`` the mixture behaves like the gas (``B_eff -> p``), which keeps cavitating
chambers at positive absolute pressure. With ``eps0 = 0`` the fluid is the pure liquid.
"""
import math

from numba import njit

from ._jit import JIT

P_ATM = 1.01325e5
"""Atmospheric pressure [Pa], the reference state of the entrained air."""


@njit(**JIT)
def bulk_modulus(p, b_liquid, eps0, p_floor):
    """Effective bulk modulus [Pa] and its pressure derivative of oil with air.

    p: absolute pressure [Pa]; b_liquid: liquid bulk modulus [Pa]; eps0: free-air
    volume fraction at atmospheric pressure [-]; p_floor: width [Pa] of the smooth floor
    at zero absolute pressure (``smooth.SmoothingScales.vacuum_floor_pa``): the law is
    evaluated at p_s = (p + sqrt(p^2 + p_floor^2)) / 2 > 0, so a Newton iterate below
    zero stays defined. Exact solutions never reach zero (B_eff ~ p as p -> 0: a
    cavitating volume's pressure decays towards zero but cannot cross it); the
    integrator rejects steps that overshoot below it.

    Parameters
    ----------
    p : float
        Absolute pressure [Pa].
    b_liquid : float
        Bulk modulus of the air-free liquid [Pa].
    eps0 : float
        Free-air volume fraction at atmospheric pressure [-].
    p_floor : float
        Width of the smooth floor at zero absolute pressure [Pa].

    Returns
    -------
    b : float
        Effective bulk modulus [Pa].
    db_dp : float
        Its derivative with respect to ``p`` [-].

    Examples
    --------
    >>> round(bulk_modulus(1e7, 1.5e9, 0.0, 10.0)[0] / 1e9, 3)
    1.5
    """
    if eps0 <= 0.0:
        return b_liquid, 0.0
    # smooth floor p_s > 0: no kink for Newton to trip on
    root = math.sqrt(p * p + p_floor * p_floor)
    dpdp = 0.5 * (1.0 + p / root)
    p = 0.5 * (p + root)
    g = eps0 * P_ATM / p
    lq = 1.0 - eps0
    phi = g / (g + lq)
    u = (1.0 - phi) / b_liquid + phi / p
    dphi = -(g / p) * lq / ((g + lq) * (g + lq))
    du = dphi * (1.0 / p - 1.0 / b_liquid) - phi / (p * p)
    b = 1.0 / u
    return b, -b * b * du * dpdp
