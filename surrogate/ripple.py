"""Analytic torque ripple of a 9-piston swash-plate motor (MODEL.md 6, paper eq 22-31).

Three parts, each a closed-form function of the design:

1. Kinematic ripple. With every chamber at the pressure of its kidney and the pressure
   switching exactly at the dead centres, the torque of z pistons is a sum of z
   half-wave-rectified cosines, whose peak-to-peak over mean is (e.g. Ivantysyn &
   Ivantysynova, Hydrostatic Pumps and Motors, 2001, sec. 2.3)

       odd z:  (pi / 2z) tan(pi / 4z)          (1.527 % for z = 9, at order 2z)
       even z: (pi / z) tan(pi / 2z)

2. Compressibility at the port transitions. A chamber of volume V meeting the other
   kidney through a relief notch whose area grows linearly to A_n over the notch
   length phi_n (then the full kidney A_k opens over the port width 2c) changes its
   pressure by the orifice law (eq 3) and mass conservation:

       d u / d theta = -(B / (V omega)) Cd A(theta) sqrt(2 u / rho),   u = |p - p_kidney|

   so sqrt(u(theta)) = sqrt(dp) - (k / 2) I(theta), k = B Cd sqrt(2/rho) / (V omega),
   I = integral of A. The compression at one dead centre (small V) and the
   decompression at the other (large V) lag by different angles: the torque loses its
   symmetry and order z appears (MODEL.md 6).
3. Line pulsation. Each pump piston that meets the high side at its bottom dead centre
   draws V_bdc dp / B from it (pre-compression through the notch), z times per pump
   revolution; with the pump's kinematic flow ripple this makes the high-side pressure,
   and with it the motor torque, pulse by about (B / V_side) dV.

Everything is vectorised over designs (numpy arrays of shape (n,)).
"""
from __future__ import annotations

import math

import numpy as np

Z = 9


def kinematic_ripple(z: int = Z) -> float:
    """Peak-to-peak over mean of the ideal flow or torque of ``z`` pistons [-].

    >>> round(kinematic_ripple(9) * 100, 3)
    1.527
    """
    if z < 1:
        raise ValueError(f"number of pistons must be >= 1, got {z}")
    if z % 2:
        return math.pi / (2 * z) * math.tan(math.pi / (4 * z))
    return math.pi / z * math.tan(math.pi / (2 * z))


def notch_area_integral(theta, a_notch, phi_n, a_kidney, half_port):
    """I(theta) = integral of the opening area [m^2 rad] from the notch tip to ``theta``.

    Area: A_n theta / phi_n over the notch, then A_n + A_k (theta - phi_n) / (2c) while
    the cylinder port (half-width c) slides onto the kidney, then A_n + A_k.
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
    [rad] past the notch tip, with k = B Cd sqrt(2/rho) / (V omega) (module docstring)."""
    root = 1.0 - k * notch_area_integral(theta, a_notch, phi_n, a_kidney, half_port) \
        / (2.0 * np.sqrt(np.maximum(dp, 1.0)))
    root = np.maximum(root, 0.0)
    return 1.0 - root * root


def transition_lag(k, dp, a_notch, phi_n, a_kidney, half_port):
    """Angle [rad] past the notch tip at which the pressure step is complete."""
    need = 2.0 * np.sqrt(np.maximum(dp, 1.0)) / k       # I(theta*) = 2 sqrt(dp) / k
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


def motor_torque_waveform(dp, k_comp, k_decomp, start, a_notch, phi_n, a_kidney, half_port,
                          piston_area=1.0, pitch_radius=1.0, tan_beta=1.0, n_grid: int = 64,
                          z: int = Z) -> np.ndarray:
    """Summed piston torque [N m] over one piston pitch, shape (n_designs, n_grid).

    dp: high minus low side [Pa]; k_comp / k_decomp: k of the compression (small chamber)
    and decompression (large chamber) transitions; start: angle [rad] past the dead
    centre where the notch tip is met (indexing plus lap). Each piston's pressure over
    the low side is dp * f(psi), psi the angle past the high kidney's start; its torque
    is A_p R tan(beta) cos(phi) times that (paper eq 30-31, with the product of eq 22).
    """
    dp = np.atleast_1d(np.asarray(dp, float))
    n = dp.shape[0]
    col = lambda v: np.broadcast_to(np.asarray(v, float), (n,))[:, None, None]  # noqa: E731
    k_c, k_d, st, an, pn, ak, hc = (col(v) for v in (k_comp, k_decomp, start, a_notch, phi_n,
                                                     a_kidney, half_port))
    dp = dp[:, None, None]
    grid = np.linspace(0.0, 2.0 * np.pi / z, n_grid, endpoint=False)[None, :, None]
    phi = grid + (2.0 * np.pi * np.arange(z) / z)[None, None, :]
    psi = np.mod(phi + 0.5 * np.pi - st, 2.0 * np.pi)      # 0 at the compression start
    on_high = psi < np.pi
    f_up = transition_fraction(psi, k_c, dp, an, pn, ak, hc)
    f_down = transition_fraction(psi - np.pi, k_d, dp, an, pn, ak, hc)
    frac = np.where(on_high, f_up, 1.0 - f_down)
    arm = col(piston_area * pitch_radius * tan_beta)[:, :, 0]
    return (np.cos(phi) * frac).sum(axis=2) * dp[:, :, 0] * arm


def motor_torque_ripple(*args, **kw) -> np.ndarray:
    """Peak-to-peak over mean [-] of ``motor_torque_waveform`` (same arguments)."""
    torque = motor_torque_waveform(*args, **kw)
    return np.ptp(torque, axis=1) / np.abs(torque.mean(axis=1))
