"""Friction with true stiction: the elasto-plastic bristle model.

Used for the motor shaft's breakaway friction (MODEL.md 2.4; the swash has none, MODEL.md
2.3). It is the LuGre model (Canudas de Wit et al., IEEE
TAC 40(3), 1995) with the elasto-plastic correction of Dupont, Hayward, Armstrong and
Altpeter (IEEE TAC 47(5), 2002): a bristle state ``z`` deflects under sliding,

    dz/dt = v - a(z, v) |v| sigma0 z / g(v),     g(v) = F_c + (F_s - F_c) exp(-(v/v_s)^2)
    F     = sigma0 z + sigma1 exp(-(v/v_s)^2) dz/dt + b v

where a = 0 while the bristle is unloading or deflected less than a fraction Z_BREAK of
its sliding deflection g / sigma0 (purely elastic presliding), rising to 1 at full
deflection. Plain LuGre (a = 1) drifts under a vibrating load (the torque ripple of the
pistons), which real stiction prevents. With the correction, a body loaded below
Z_BREAK * F_s under such a vibration does not move, and under a constant load below
F_s it holds (steady sliding needs a = 1, i.e. the full deflection g / sigma0). Above
breakaway the force falls to the Coulomb level F_c plus viscous b v (Stribeck curve).
|v| and sign(v) are smoothed over ``v_eps`` and the onset of ``a`` over ``w_onset``
(``smooth.SmoothingScales``), so the Jacobian is finite.
"""
import math

from numba import njit

from ._jit import JIT

from .smooth import closing_clamp01, smooth_abs, smooth_sign

Z_BREAK = 0.7
"""Fraction of the sliding bristle deflection below which presliding is purely elastic."""

G_FLOOR = 1e-3
"""Smallest sliding friction level [N or N m]: keeps the bristle law defined when a
design sets its friction to zero (the force is then at most this, negligible)."""


@njit(**JIT)
def stribeck_level(v, f_coulomb, f_static, v_s):
    """g(v) [N or N m] and dg/dv: the steady sliding friction without viscous part.

    Parameters
    ----------
    v : float
        Sliding speed [m/s or rad/s].
    f_coulomb, f_static : float
        Coulomb and static (breakaway) level [N or N m].
    v_s : float
        Stribeck speed [m/s or rad/s].

    Returns
    -------
    g : float
        G_FLOOR + f_coulomb + (f_static - f_coulomb) exp(-(v / v_s)^2) [N or N m].
    dg_dv : float
        Its derivative with respect to ``v``.
    """
    x = v / v_s
    ex = math.exp(-x * x)
    g = G_FLOOR + f_coulomb + (f_static - f_coulomb) * ex
    return g, (f_static - f_coulomb) * ex * (-2.0 * x / v_s)


@njit(**JIT)
def bristle_friction(v, z, f_coulomb, f_static, v_s, sigma0, sigma1, b, v_eps, w_onset):
    """Elasto-plastic bristle rate and friction force.

    Returns (dz/dt, d(dz/dt)/dv, d(dz/dt)/dz, F, dF/dv, dF/dz).

    Parameters
    ----------
    v : float
        Sliding speed [m/s or rad/s].
    z : float
        Bristle deflection [m or rad].
    f_coulomb, f_static : float
        Coulomb and static level [N or N m].
    v_s : float
        Stribeck speed.
    sigma0 : float
        Bristle stiffness [N/m or N m/rad].
    sigma1 : float
        Bristle damping at rest [N s/m or N m s/rad].
    b : float
        Viscous coefficient [N s/m or N m s/rad].
    v_eps : float
        Width of the smoothed |v| and sign(v) at zero speed.
    w_onset : float
        Blend of the elasto-plastic onset.

    Returns
    -------
    tuple of float
        (dz/dt, d(dz/dt)/dv, d(dz/dt)/dz, F, dF/dv, dF/dz): the bristle rate and the
        friction force [N or N m] with their derivatives.
    """
    g, dg = stribeck_level(v, f_coulomb, f_static, v_s)
    av, dav = smooth_abs(v, v_eps)
    sv, dsv = smooth_sign(v, v_eps)
    zn = sigma0 * z / g
    dzn_dz = sigma0 / g
    dzn_dv = -sigma0 * z * dg / (g * g)
    span = 1.0 - Z_BREAK
    a, da = closing_clamp01((zn * sv - Z_BREAK) / span, w_onset)
    da_dz = da * sv * dzn_dz / span
    da_dv = da * (dzn_dv * sv + zn * dsv) / span
    zr = v - a * av * zn
    dzr_dz = -(da_dz * av * zn + a * av * dzn_dz)
    dzr_dv = 1.0 - (da_dv * av * zn + a * dav * zn + a * av * dzn_dv)
    x = v / v_s
    s1 = sigma1 * math.exp(-x * x)
    ds1 = s1 * (-2.0 * x / v_s)
    f = sigma0 * z + s1 * zr + b * v
    df_dv = s1 * dzr_dv + ds1 * zr + b
    df_dz = sigma0 + s1 * dzr_dz
    return zr, dzr_dv, dzr_dz, f, df_dv, df_dz
