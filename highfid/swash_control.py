"""Electro-proportional swash control (paper section 2.1.3, eq 16-19).

Chain: solenoid currents -> 4-way directional valve spool -> servo chamber pressures
-> servo piston (eq 19) -> swash angle (alpha = x / arm, linkage of arm ``arm``).

* Solenoids: each pulls the spool toward its side in proportion to the current above
  the threshold current, saturating at the full-stroke current; the spool position is
  the net normalised command y in [-1, 1] (forward minus reverse).
* Directional valve, open centre to case: servo chamber 1 is fed from the charge line
  through an opening A_v*y (y > 0) and drained to case through A_v*(1 - y); chamber 2
  mirrors it with -y. At y = 0 both chambers drain, so a de-energised pump returns to
  neutral on its springs. The control flow is taken from the charge node (section 2.1.3).
* Servo piston (eq 19): M x'' + c x' + K (x - x_null) = A_s (p_s1 - p_s2) + F_swivel
  + F_stop, with the centring spring of rate K whose force vanishes at its mechanical
  null x_null (the paper's eq 17 writes K (x + x_preload): x_null = -x_preload), the
  viscous damping c (eq 18), the swivel force F_swivel = M_x / arm from ``pump`` and
  stiff end stops at +-x_max = arm * alpha_max.

Nothing else acts on the servo piston: no dry friction, so at neutral (solenoids off,
both servo chambers drained to case) the swash settles at the one angle where the spring
and the mean swivel force balance, K (x - x_null) = M_x(x) / arm, and that angle is a
property of the design (x_null, the pivot offset e, the valve-plate timing and the loop
pressures through M_x), not of the path that led there (MODEL.md 2.3).
"""
from numba import njit

from ._jit import JIT

from .smooth import closing_clamp01, closing_ramp


@njit(**JIT)
def spool_command(i_fwd, i_rev, i_threshold, i_full, w):
    """Normalised spool position y in [-1, 1] from the solenoid currents [A]; ``w`` is
    the blend of the threshold and saturation corners (fraction of the current span).

    Parameters
    ----------
    i_fwd, i_rev : float
        Forward and reverse solenoid currents [A].
    i_threshold, i_full : float
        Current where the spool starts to move and where it is fully over [A].
    w : float
        Corner blend, a fraction of i_full - i_threshold.

    Returns
    -------
    float
        The spool position y [-], +1 fully forward, -1 fully reverse.
    """
    span = i_full - i_threshold
    yf, _ = closing_clamp01((i_fwd - i_threshold) / span, w)
    yr, _ = closing_clamp01((i_rev - i_threshold) / span, w)
    return yf - yr


@njit(**JIT)
def valve_openings(y, area_max, w):
    """Areas [m^2] of the four metering edges: (supply->S1, S1->case, supply->S2, S2->case).

    A covered edge is shut (``closing_clamp01``, blend ``w`` of the spool travel).

    Parameters
    ----------
    y : float
        Normalised spool position [-].
    area_max : float
        Full area of an edge [m^2].
    w : float
        Blend, a fraction of the spool travel.

    Returns
    -------
    tuple of float
        The four areas [m^2].
    """
    a_s1, _ = closing_clamp01(y, w)
    a_d1, _ = closing_clamp01(1.0 - y, w)
    a_s2, _ = closing_clamp01(-y, w)
    a_d2, _ = closing_clamp01(1.0 + y, w)
    return area_max * a_s1, area_max * a_d1, area_max * a_s2, area_max * a_d2


@njit(**JIT)
def centring_spring_force(x, k, x_null):
    """Restoring force [N] of the centring spring (eq 17, F = -K (x - x_null)) and dF/dx.

    Parameters
    ----------
    x : float
        Servo piston position [m].
    k : float
        Spring rate K [N/m].
    x_null : float
        Mechanical null [m].

    Returns
    -------
    force : float
        The force [N].
    df_dx : float
        Its derivative [N/m], -K.

    Examples
    --------
    >>> centring_spring_force(4e-5, 6e4, 4e-5)
    (0.0, -60000.0)
    """
    return -k * (x - x_null), -k


@njit(**JIT)
def end_stop_force(x, v, x_max, k_stop, c_stop, w):
    """Force [N] of the stiff, damped end stops at +-x_max, with dF/dx and dF/dv; ``w`` is
    the contact blend [m] (no force before contact).

    Parameters
    ----------
    x, v : float
        Servo piston position [m] and velocity [m/s].
    x_max : float
        Position of the stops [m].
    k_stop : float
        Stop stiffness [N/m].
    c_stop : float
        Stop damping [N s/m].
    w : float
        Contact blend [m].

    Returns
    -------
    force : float
        The force [N].
    df_dx : float
        dF/dx [N/m].
    df_dv : float
        dF/dv [N s/m].
    """
    rp, drp = closing_ramp(x - x_max, w)
    rn, drn = closing_ramp(-x - x_max, w)
    f = -k_stop * (rp - rn) - c_stop * v * (drp + drn)
    return f, -k_stop * (drp + drn), -c_stop * (drp + drn)
