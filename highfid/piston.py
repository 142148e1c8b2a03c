"""Piston kinematics of a swash-plate unit (paper eq 7-8, signs per MODEL.md section 1).

The chamber of piston ``i`` at angle ``theta_i`` on pitch radius ``R``, under a swash
plate at angle ``alpha`` whose pivot is offset by ``e`` from the shaft axis, has the
volume

    V_i = V_d + A_p * ((R + |e|) tan(alpha_max) + (R sin(theta_i) - e) tan(alpha))

so that V_i >= V_d and, for alpha > 0 and omega > 0, the chamber shrinks on the arc
cos(theta_i) < 0 (port B delivers, MODEL.md section 1). Its rate (eq 8 with the signs
of this convention) is

    dV_i/dt = A_p * ((R sin(theta_i) - e) sec^2(alpha) dalpha/dt + R cos(theta_i) tan(alpha) omega).

The paper writes eq (7) with the opposite sign of the stroke; the physics is the same.
The same function serves the motor (fixed alpha = beta, e = 0): its chambers fill on
the arc cos(theta) > 0 (port A) when omega > 0.
"""
from numba import njit

from ._jit import JIT


@njit(**JIT)
def chamber_volume(v_dead, a_p, r, e, tan_a, tan_amax, sin_t):
    """Chamber volume [m^3] (eq 7 in this project's sign convention)."""
    return v_dead + a_p * ((r + abs(e)) * tan_amax + (r * sin_t - e) * tan_a)


@njit(**JIT)
def chamber_volume_rate(a_p, r, e, tan_a, sec2_a, alpha_dot, sin_t, cos_t, omega):
    """Chamber volume rate dV/dt [m^3/s] (eq 8 in this project's sign convention)."""
    return a_p * ((r * sin_t - e) * sec2_a * alpha_dot + r * cos_t * tan_a * omega)


@njit(**JIT)
def piston_acceleration(r, tan_a, sin_t, omega):
    """Axial piston acceleration [m/s^2] at constant speed and angle: -R tan(a) w^2 sin(theta).

    The axial coordinate grows with the chamber (toward the swash plate); the paper's
    eq (12) gives the inertia force ``-m * acc`` with its own sign of the stroke.
    """
    return -r * tan_a * omega * omega * sin_t


@njit(**JIT)
def bore_leakage_conductance(d_p, clearance, length, mu):
    """Laminar leakage conductance [m^3/(s Pa)] of the piston-bore gap.

    Concentric annulus of diameter d, radial clearance h, length L (MODEL.md 2.1):
    Q = pi d h^3 / (12 mu L) * dp.
    """
    return 3.141592653589793 * d_p * clearance ** 3 / (12.0 * mu * length)
