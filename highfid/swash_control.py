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
* Servo piston (eq 19): M x'' = A_s (p_s1 - p_s2) - K x - F_pre sign(x) - c x'
  - F_friction + F_swivel - F_stop, with a pair of centring springs of rate K and
  preload F_pre, the swivel force F_swivel = M_x / arm from ``pump``, the LuGre friction
  from ``friction`` and stiff end stops at +-x_max = arm * alpha_max.
"""
from numba import njit

from ._jit import JIT

from .smooth import clamp01, ramp, smooth_sign


@njit(**JIT)
def spool_command(i_fwd, i_rev, i_threshold, i_full):
    """Normalised spool position y in [-1, 1] from the solenoid currents [A]."""
    span = i_full - i_threshold
    yf, _ = clamp01((i_fwd - i_threshold) / span, 0.02)
    yr, _ = clamp01((i_rev - i_threshold) / span, 0.02)
    return yf - yr


@njit(**JIT)
def valve_openings(y, area_max):
    """Areas [m^2] of the four metering edges: (supply->S1, S1->case, supply->S2, S2->case)."""
    a_s1, _ = clamp01(y, 0.02)
    a_d1, _ = clamp01(1.0 - y, 0.02)
    a_s2, _ = clamp01(-y, 0.02)
    a_d2, _ = clamp01(1.0 + y, 0.02)
    return area_max * a_s1, area_max * a_d1, area_max * a_s2, area_max * a_d2


@njit(**JIT)
def centring_spring_force(x, k, preload, x_eps):
    """Restoring force [N] of the preloaded centring spring pair and dF/dx."""
    s, ds = smooth_sign(x, x_eps)
    return -k * x - preload * s, -k - preload * ds


@njit(**JIT)
def end_stop_force(x, v, x_max, k_stop, c_stop, w):
    """Force [N] of the stiff, damped end stops at +-x_max, with dF/dx and dF/dv."""
    rp, drp = ramp(x - x_max, w)
    rn, drn = ramp(-x - x_max, w)
    f = -k_stop * (rp - rn) - c_stop * v * (drp + drn)
    return f, -k_stop * (drp + drn), -c_stop * (drp + drn)
