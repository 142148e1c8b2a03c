"""Friction with stiction: the LuGre model (Canudas de Wit et al., IEEE TAC 40(3), 1995).

Used for the swash servo's Coulomb friction (MODEL.md 2.3) and for the motor shaft's
breakaway friction (MODEL.md 2.4). A bristle state ``z`` deflects under sliding:

    dz/dt = v - sigma0 |v| z / g(v),     g(v) = F_c + (F_s - F_c) exp(-(v / v_s)^2)
    F     = sigma0 z + sigma1 exp(-(v / v_s)^2) dz/dt + b v

Below the breakaway force ``F_s`` the body sticks (z settles, v -> 0) instead of
creeping, which is what holds a swash plate off centre or a motor at rest; above it the
force falls to the Coulomb level ``F_c`` plus viscous ``b v`` (Stribeck curve). The
micro-damping sigma1 fades with speed so that it damps presliding only. |v| is
smoothed (``smooth_abs``) so the Jacobian stays finite.
"""
import math

from numba import njit

from .smooth import smooth_abs


@njit(cache=True)
def stribeck_level(v, f_coulomb, f_static, v_s):
    """g(v) [N or N m] and dg/dv: the steady sliding friction without viscous part."""
    x = v / v_s
    ex = math.exp(-x * x)
    return f_coulomb + (f_static - f_coulomb) * ex, (f_static - f_coulomb) * ex * (-2.0 * x / v_s)


@njit(cache=True)
def lugre(v, z, f_coulomb, f_static, v_s, sigma0, sigma1, b, v_eps):
    """LuGre bristle rate and friction force.

    Returns (dz/dt, d(dz/dt)/dv, d(dz/dt)/dz, F, dF/dv, dF/dz).
    """
    g, dg = stribeck_level(v, f_coulomb, f_static, v_s)
    av, dav = smooth_abs(v, v_eps)
    zr = v - sigma0 * av * z / g
    dzr_dv = 1.0 - sigma0 * z * (dav * g - av * dg) / (g * g)
    dzr_dz = -sigma0 * av / g
    x = v / v_s
    s1 = sigma1 * math.exp(-x * x)
    ds1 = s1 * (-2.0 * x / v_s)
    f = sigma0 * z + s1 * zr + b * v
    df_dv = s1 * dzr_dv + ds1 * zr + b
    df_dz = sigma0 + s1 * dzr_dz
    return zr, dzr_dv, dzr_dz, f, df_dv, df_dz
