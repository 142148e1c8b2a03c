"""Pump rotating group: per-piston axial force and swash moment (paper eq 10-15).

Force of piston ``i`` on the swash plate along the shaft axis (eq 10-12; the slipper and
bore friction of eq 10 are neglected, as in the paper):

    F_z,i = A_p (p_i - p_case) - m_p * a_i,   a_i = -R tan(alpha) omega^2 sin(theta_i)

Moment about the swash pivot, in the direction of increasing alpha. The paper's eq (14)
gives the arm (R sin(theta_i) - e) / cos(alpha) on the force normal to the plate
F_z / cos(alpha) (eq 13); by virtual work on the chamber volume of ``piston`` this is

    M_i = F_z,i (R sin(theta_i) - e) sec^2(alpha)            (eq 14-15 summed over 9)

With the pressure transitions exactly at the dead centres and e = 0 the high-pressure
arc is symmetric in sin(theta) and the mean moment vanishes; a transition lagged by the
relief notch gives a mean moment proportional to the pressure difference (MODEL.md 6).
"""
from numba import njit

from ._jit import JIT


@njit(**JIT)
def piston_axial_force(a_p, dp_case, m_p, r, tan_a, sin_t, omega):
    """Axial force [N] of one piston on the swash plate (eq 10-12), and dF/d(tan alpha).

    Parameters
    ----------
    a_p : float
        Piston area [m^2].
    dp_case : float
        Chamber pressure over case pressure [Pa].
    m_p : float
        Mass of a piston and its slipper [kg].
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
    force : float
        The axial force [N].
    df_dtan : float
        Its derivative with respect to tan(alpha) [N].
    """
    inertia = m_p * r * omega * omega * sin_t
    return a_p * dp_case + inertia * tan_a, inertia


@njit(**JIT)
def swash_moment_arm(r, e, sin_t, sec2_a):
    """Arm [m] that turns the axial piston force into the moment on the swash (eq 14).

    Parameters
    ----------
    r : float
        Pitch radius [m].
    e : float
        Offset of the swash pivot [m].
    sin_t : float
        sin of the piston's angle [-].
    sec2_a : float
        sec^2 of the swash angle [-].

    Returns
    -------
    float
        The arm (R sin(theta) - e) sec^2(alpha) [m].
    """
    return (r * sin_t - e) * sec2_a
