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
    """Chamber volume [m^3] (eq 7 in this project's sign convention).

    Parameters
    ----------
    v_dead : float
        Dead volume [m^3].
    a_p : float
        Piston area [m^2].
    r : float
        Pitch radius [m].
    e : float
        Offset of the swash pivot [m].
    tan_a, tan_amax : float
        tan of the swash angle and of its largest value [-].
    sin_t : float
        sin of the piston's angle [-].

    Returns
    -------
    float
        The chamber volume [m^3].
    """
    return v_dead + a_p * ((r + abs(e)) * tan_amax + (r * sin_t - e) * tan_a)


@njit(**JIT)
def chamber_volume_rate(a_p, r, e, tan_a, sec2_a, alpha_dot, sin_t, cos_t, omega):
    """Chamber volume rate dV/dt [m^3/s] (eq 8 in this project's sign convention).

    Parameters
    ----------
    a_p : float
        Piston area [m^2].
    r : float
        Pitch radius [m].
    e : float
        Offset of the swash pivot [m].
    tan_a, sec2_a : float
        tan and sec^2 of the swash angle [-].
    alpha_dot : float
        Swash angle rate [rad/s].
    sin_t, cos_t : float
        sin and cos of the piston's angle [-].
    omega : float
        Shaft speed [rad/s].

    Returns
    -------
    float
        dV/dt [m^3/s].
    """
    return a_p * ((r * sin_t - e) * sec2_a * alpha_dot + r * cos_t * tan_a * omega)


@njit(**JIT)
def piston_acceleration(r, tan_a, sin_t, omega):
    """Axial piston acceleration [m/s^2] at constant speed and angle: -R tan(a) w^2 sin(theta).

    The axial coordinate grows with the chamber (toward the swash plate); the paper's
    eq (12) gives the inertia force ``-m * acc`` with its own sign of the stroke.

    Parameters
    ----------
    r : float
        Pitch radius [m].
    tan_a : float
        tan of the swash angle [-].
    sin_t : float
        sin of the piston's angle [-].
    omega : float
        Shaft speed [rad/s].

    Returns
    -------
    float
        The axial acceleration [m/s^2].
    """
    return -r * tan_a * omega * omega * sin_t


@njit(**JIT)
def bore_leakage_conductance(d_p, clearance, length, mu):
    """Laminar leakage conductance [m^3/(s Pa)] of the piston-bore gap.

    Concentric annulus of diameter d, radial clearance h, length L (MODEL.md 2.1):
    Q = pi d h^3 / (12 mu L) * dp.

    Parameters
    ----------
    d_p : float
        Piston diameter [m].
    clearance : float
        Radial clearance h [m].
    length : float
        Gap length L [m].
    mu : float
        Oil viscosity [Pa s].

    Returns
    -------
    float
        The conductance [m^3/(s Pa)].

    Examples
    --------
    A 20 mm piston with 10 um clearance over 30 mm in oil of 0.03 Pa s:
    pi 0.02 (1e-5)^3 / (12 0.03 0.03) = 6.2832e-17 / 0.0108 = 5.8178e-15 m^3/(s Pa), so
    100 bar leak 5.8e-8 m^3/s (3.5 cm^3/min):

    >>> round(bore_leakage_conductance(0.02, 1e-5, 0.03, 0.03) * 1e15, 4)
    5.8178
    """
    return 3.141592653589793 * d_p * clearance ** 3 / (12.0 * mu * length)
