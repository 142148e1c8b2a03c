"""The closed-form lag of a chamber's pressure step through a relief notch (paper eq 3, 8):
how far past the notch tip the step completes (``transition_lag``) and its mean lag
(``transition_mean_lag``), which shifts the pressure arc's edge in the mean swivel moment
of ``rom_design.swivel_moment``.

A chamber of volume V meeting the other kidney through a relief notch whose area grows
linearly to A_n over the notch length phi_n (then the kidney A_k opens over the port
width 2c) changes its pressure by the orifice law (eq 3) and mass conservation,
ignoring the piston's own motion: d u / d theta = -(B / (V omega)) Cd A(theta)
sqrt(2 u / rho), u = |p - p_kidney|, so sqrt(u(theta)) = sqrt(dp) - (k / 2) I(theta),
k = B Cd sqrt(2/rho) / (V omega), I = integral of A. Good for the mean moment a lag
gives; the ripple needs the resolved transition (``ripple.chamber_cycle``).
"""
from __future__ import annotations

import numpy as np


def notch_area_integral(theta, a_notch, phi_n, a_kidney, half_port):
    """I(theta) = integral of the opening area [m^2 rad] from the notch tip to ``theta``.

    Area: A_n theta / phi_n over the notch, then A_n + A_k (theta - phi_n) / (2c) while
    the cylinder port (half-width c) slides onto the kidney, then A_n + A_k (the
    sharp-edged trapezoid of ``highfid.valve_plate.kidney_area``, MODEL.md 2.3).

    Parameters
    ----------
    theta : float or numpy.ndarray
        Angle past the notch tip [rad] (negative: 0).
    a_notch : float or numpy.ndarray
        Notch area at its root A_n [m^2].
    phi_n : float or numpy.ndarray
        Notch length [rad].
    a_kidney : float or numpy.ndarray
        Full kidney area A_k [m^2].
    half_port : float or numpy.ndarray
        Cylinder port half-width c [rad].

    Returns
    -------
    float or numpy.ndarray
        I(theta) [m^2 rad].

    Examples
    --------
    At the notch root the triangle A_n phi_n / 2 = 3e-6 * 0.2 / 2 = 3e-7; once the port
    has slid on (theta = phi_n + 2c = 0.4) add the trapezoid A_n 2c + A_k c =
    6e-7 + 1e-5, 1.09e-5 in all:

    >>> a = (3e-6, 0.2, 1e-4, 0.1)
    >>> i = notch_area_integral(np.array([0.2, 0.4]), *a)
    >>> np.round(i, 12)
    array([3.00e-07, 1.09e-05])
    """
    th = np.maximum(theta, 0.0)
    t1 = np.minimum(th, phi_n)
    i = a_notch * t1 * t1 / (2.0 * phi_n)
    t2 = np.clip(th - phi_n, 0.0, 2.0 * half_port)
    i = i + a_notch * t2 + a_kidney * t2 * t2 / (4.0 * half_port)
    t3 = np.maximum(th - phi_n - 2.0 * half_port, 0.0)
    return i + (a_notch + a_kidney) * t3


def transition_fraction(theta, k, dp, a_notch, phi_n, a_kidney, half_port):
    """Completed fraction (0..1) of a chamber's pressure step ``dp`` [Pa] at ``theta``
    [rad] past the notch tip, with k = B Cd sqrt(2/rho) / (V omega) (module docstring).

    The orifice law (paper eq 3) with mass conservation (eq 8, the piston's motion
    ignored) gives sqrt(u) = sqrt(dp) - (k / 2) I(theta) for the remaining step u, so
    f = 1 - (1 - k I / (2 sqrt(dp)))^2.

    Parameters
    ----------
    theta : float or numpy.ndarray
        Angle past the notch tip [rad].
    k : float or numpy.ndarray
        B Cd sqrt(2 / rho) / (V omega) [Pa^0.5 / (m^2 rad)]: ``rom_design.lag_k``.
    dp : float or numpy.ndarray
        Pressure step [Pa] (floored at 1 Pa).
    a_notch, phi_n, a_kidney, half_port
        The opening, as in ``notch_area_integral`` [m^2, rad, m^2, rad].

    Returns
    -------
    float or numpy.ndarray
        Completed fraction [-], 0 at the tip and 1 from ``transition_lag`` on.

    Examples
    --------
    Half the opening integral the step needs, I = sqrt(dp) / k, leaves
    sqrt(u) = sqrt(dp) / 2, so three quarters of the step are done. In the notch
    I = A_n theta^2 / (2 phi_n) grows as theta^2, so that is at theta* / sqrt(2):

    >>> k, dp, a = 2e10, 2e5, (3e-6, 0.2, 1e-4, 0.1)
    >>> th = transition_lag(k, dp, *a)
    >>> round(float(transition_fraction(th / np.sqrt(2.0), k, dp, *a)), 9)
    0.75
    >>> float(transition_fraction(th, k, dp, *a)), float(transition_fraction(0.0, k, dp, *a))
    (1.0, 0.0)
    """
    root = 1.0 - k * notch_area_integral(theta, a_notch, phi_n, a_kidney, half_port) \
        / (2.0 * np.sqrt(np.maximum(dp, 1.0)))
    root = np.maximum(root, 0.0)
    return 1.0 - root * root


def _area_integral_to_finish(k, dp):
    """I(theta*) = 2 sqrt(dp) / k [m^2 rad]: the opening a step ``dp`` needs to complete."""
    return 2.0 * np.sqrt(np.maximum(dp, 1.0)) / k


def transition_lag(k, dp, a_notch, phi_n, a_kidney, half_port):
    """Angle [rad] past the notch tip at which the pressure step is complete.

    The step completes when I(theta*) = 2 sqrt(dp) / k (``transition_fraction``);
    I is inverted piecewise (notch: square root; port sliding on: the quadratic's root;
    full opening: linear).

    Parameters
    ----------
    k : float or numpy.ndarray
        B Cd sqrt(2 / rho) / (V omega) [Pa^0.5 / (m^2 rad)].
    dp : float or numpy.ndarray
        Pressure step [Pa] (floored at 1 Pa).
    a_notch, phi_n, a_kidney, half_port
        The opening, as in ``notch_area_integral`` [m^2, rad, m^2, rad].

    Returns
    -------
    float or numpy.ndarray
        theta* [rad].

    Examples
    --------
    Within the notch theta* = sqrt(2 phi_n I* / A_n) with I* = 2 sqrt(dp) / k: for
    k = 2e10, dp = 2e5 Pa, I* = 4.4721e-8 m^2 rad (below the notch's 3e-7), so
    theta* = sqrt(2 * 0.2 * 4.4721e-8 / 3e-6) = 0.077219 rad:

    >>> round(float(transition_lag(2e10, 2e5, 3e-6, 0.2, 1e-4, 0.1)), 6)
    0.077219
    """
    need = _area_integral_to_finish(k, dp)
    notch = a_notch * phi_n / 2.0
    # invert I piecewise: notch part, port-sliding part (quadratic), full opening
    th1 = np.sqrt(2.0 * phi_n * need / a_notch)
    a = a_kidney / (4.0 * half_port)
    r = need - notch
    t2 = (-a_notch + np.sqrt(a_notch * a_notch + 4.0 * a * np.maximum(r, 0.0))) / (2.0 * a)
    full = notch + a_notch * 2.0 * half_port + a_kidney * half_port
    t3 = (need - full) / (a_notch + a_kidney)
    return np.where(need <= notch, th1,
                    np.where(t2 <= 2.0 * half_port, phi_n + t2, phi_n + 2.0 * half_port + t3))


_GL3_X, _GL3_W = np.polynomial.legendre.leggauss(3)


def transition_mean_lag(k, dp, a_notch, phi_n, a_kidney, half_port):
    """Mean lag [rad] of a pressure step: the integral of the unfinished fraction,
    int_0^theta* (1 - f(theta)) dtheta, with theta* = ``transition_lag``.

    A pressure arc whose edge ramps by f(theta) gives, to first order in the lag, the
    mean swivel moment of a sharp edge shifted by this angle, not by the angle at which
    the step completes. Within the notch (area linear in theta) it is 8/15 of theta*.
    The integrand (1 - I(theta) / I*)^2 is a polynomial of degree <= 4 on each piece of
    the opening area (notch, port sliding on, full opening), so a 3-point Gauss-Legendre
    rule per piece is exact.

    Parameters
    ----------
    k : float or numpy.ndarray
        B Cd sqrt(2 / rho) / (V omega) [Pa^0.5 / (m^2 rad)].
    dp : float or numpy.ndarray
        Pressure step [Pa].
    a_notch, phi_n, a_kidney, half_port
        The opening, as in ``notch_area_integral`` [m^2, rad, m^2, rad].

    Returns
    -------
    float or numpy.ndarray
        Mean lag [rad].

    Examples
    --------
    Within the notch I / I* = (theta / theta*)^2, and the integral of (1 - x^2)^2 over
    [0, 1] is 1 - 2/3 + 1/5 = 8/15 = 0.533333:

    >>> k, dp = 2e10, 2e5
    >>> th = transition_lag(k, dp, 3e-6, 0.2, 1e-4, 0.1)
    >>> round(float(transition_mean_lag(k, dp, 3e-6, 0.2, 1e-4, 0.1) / th), 6)
    0.533333
    """
    th = transition_lag(k, dp, a_notch, phi_n, a_kidney, half_port)
    need = _area_integral_to_finish(k, dp)
    edges = (0.0, np.minimum(th, phi_n), np.minimum(th, phi_n + 2.0 * half_port), th)
    total = 0.0
    for lo, hi in zip(edges[:-1], edges[1:]):
        mid, half = 0.5 * (hi + lo), 0.5 * (hi - lo)
        for x, w in zip(_GL3_X, _GL3_W):
            unfinished = 1.0 - notch_area_integral(mid + half * x, a_notch, phi_n, a_kidney,
                                                   half_port) / need
            total = total + w * half * np.maximum(unfinished, 0.0) ** 2
    return total
