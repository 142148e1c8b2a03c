"""The servo piston on its end stop at full stroke, and the flow its chamber draws from
the charge node (paper eq 14-15, 19; ``highfid.circuit``, ``highfid.swash_control``).

At full stroke the servo piston rests on its end stop, held there by the pressure of the
chamber the spool feeds from the charge node. The swivel moment is not steady: each pump
chamber that meets the high kidney pushes on the plate at its arm R sin(theta), so the
moment pulses z times a revolution (38 N m peak to peak at 600 psi, 64 at 1500), and the
piston moves on the stop's compliance by 10-15 um. The fed chamber breathes with it, in
and out of the charge node through the spool's open edge: 3.4-5.1 l/min peak to peak in
the full model at three corners of the check set v300 at 1800 rpm, 0.7 with a stop 20
times as stiff. The charge node feeds the low side through check valve 2, so the
breathing reaches the low side's pressure at the pump's pitch (``low_side``): at those
designs the pump-locked part of the low side's pulsation is 0.21-0.34 bar peak to peak
in the full model, of which the reduced model without the breathing had 0.16-0.21; at
one of them (design 90: 1800 rpm, 623 psi, the longest notch) 0.339 bar in the full
model, 0.209 with the stiff stop, 0.307 in the reduced model with the breathing and
0.196 without (its shape correlating 0.96 and 0.99 with the full model's). The flow
this module gives at design 90 is 6.4 l/min peak to peak against the full model's 5.1
(7.9 with the spool edge taken laminar), its shape over the pitch correlating 0.98 with
the full model's; the charge node is held steady here.

Per harmonic k of the pitch frequency (omega = k z omega_p) the piston follows the
moment's force M / arm through its impedance

    Z = K_net - m omega^2 + i omega c + a_s^2 i omega / (G + i omega C_1)
        + a_s^2 i omega / (G + i omega C_2),

K_net the stop's stiffness and the centring spring less the pump pistons' inertia
(``rom_design.inertia_stiffness``), c the servo's and the stop's damping, and each servo
chamber a compliance C = V / B behind its spool edge's conductance G: the fed chamber at
its largest, at charge pressure, the drained one at its smallest, at case pressure. The
fed chamber's pressure swings by about 0.6 bar, six times the orifices' transition
pressure, where ``highfid.orifice.orifice_flow`` follows the square-root law, so G is
the law's equivalent conductance at that swing (``edge_conductance``), not its laminar
slope (which made the flow 55 % too large at design 90). The flow drawn from the charge
node is the fed chamber's edge flow, G a_s i omega X / (G + i omega C_1). The charge node
is held at its mean here; the low side's solve (``low_side.low_side_pulsation``) then
draws the flow from it.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .chamber_cycle import ring_sum
from .rom_design import bulk_modulus_of_designs, inertia_stiffness


@njit(cache=True)
def swivel_moment_wave(pr, idx, area, r, e, tan_a, p_case, z, one, out):
    """The pump's swivel moment [N m] over one pitch from one chamber's pressure over a
    revolution: the sum over the z pistons of A (p_i - p_case) (R sin(theta_i) - e)
    sec^2(alpha) (paper eq 14-15; ``highfid.pump.swash_moment_arm``). The pistons'
    inertia adds a steady moment only (their sin^2 terms sum to z / 2), left out.

    Parameters
    ----------
    pr : numpy.ndarray, shape (n,)
        The chamber's pressure at theta_k = idx + 2 pi (k + 1) / n [Pa, absolute]
        (``chamber_cycle.chamber_cycle``).
    idx : float
        The pump's plate index [rad].
    area, r, e, tan_a : float
        Piston area [m^2], pitch radius [m], pivot offset [m], tan of the swash angle.
    p_case : float
        Case pressure [Pa, absolute].
    z : int
        Number of pistons.
    one : numpy.ndarray, shape (n,)
        Work array.
    out : numpy.ndarray, shape (n // z,)
        Filled with the moment over one pitch [N m].

    Returns
    -------
    None
        The result is written into ``out``.
    """
    n = pr.size
    dth = 2.0 * math.pi / n
    sec2 = 1.0 + tan_a * tan_a
    for k in range(n):
        th = idx + dth * (k + 1)
        one[k] = area * (pr[k] - p_case) * (r * math.sin(th) - e) * sec2
    ring_sum(one, z, n // z, out)


SQRT_LAW_GAIN = 1.1125
"""First-harmonic gain of the square-root law, (2 / pi) * integral_0^pi sin(phi)^1.5 dphi:
the flow k sign(dp) sqrt|dp| under dp = a sin(phi) has the fundamental 1.1125 k sqrt(a)
sin(phi), so its equivalent conductance is 1.1125 k / sqrt(a)."""


N_EDGE_PASSES = 4
"""Fixed-point passes of ``breathing_flow``'s edge conductance at its swing."""


@njit(cache=True)
def edge_conductance(kq, dp_t, swing):
    """Equivalent linear conductance [m^3/(s Pa)] of an orifice of ``kq`` = A cq under a
    pressure swing of amplitude ``swing`` [Pa] (``highfid.orifice.orifice_flow``'s law,
    Q = kq dp / (dp^2 + dp_t^2)^(1/4), eq 3): kq / ((swing / g^2)^2 + dp_t^2)^(1/4),
    g = ``SQRT_LAW_GAIN``: the laminar kq / sqrt(dp_t) for a swing well below the
    transition pressure, the square-root law's first harmonic well above it.

    Parameters
    ----------
    kq : float
        Open area times cq [m^3.5 / kg^0.5].
    dp_t : float
        The orifice's transition pressure [Pa].
    swing : float
        Amplitude of the pressure drop's oscillation [Pa].

    Returns
    -------
    float
    """
    return kq / ((swing / SQRT_LAW_GAIN ** 2) ** 2 + dp_t * dp_t) ** 0.25


@njit(cache=True)
def breathing_flow(moment, omega_pitch, arm, a_s, k_net, mass, damping, kq, dp_t, c_fed,
                   c_drained, out):
    """Flow [m^3/s] the fed servo chamber draws from the charge node over one pitch of the
    pump, under the swivel moment's pulsation ``moment`` (module docstring), by harmonic:
    a discrete Fourier series of the pitch's samples (the mean moment only presses the
    stop). The spool edges' conductance is the equivalent one at the fed chamber's own
    pressure swing (``edge_conductance``), found by a few fixed-point passes from the
    laminar one.

    Parameters
    ----------
    moment : numpy.ndarray, shape (m,)
        The swivel moment over one pitch [N m] (``swivel_moment_wave``).
    omega_pitch : float
        The pitch's angular frequency z omega_p [rad/s].
    arm : float
        Servo arm [m] (force = moment / arm).
    a_s : float
        Servo piston area [m^2].
    k_net : float
        The stop's stiffness and the spring less the pistons' inertia [N/m].
    mass : float
        Servo piston mass [kg].
    damping : float
        The servo's and the stop's viscous damping [N s/m].
    kq : float
        A spool edge's open area times cq [m^3.5 / kg^0.5].
    dp_t : float
        The orifices' transition pressure [Pa].
    c_fed, c_drained : float
        The two servo chambers' compliances V / B [m^3/Pa].
    out : numpy.ndarray, shape (m,)
        Filled with the flow from the charge node into the fed chamber [m^3/s].

    Returns
    -------
    None
        The result is written into ``out``.
    """
    m = moment.size
    n_h = m // 2
    cs = np.empty(m)                     # cos and sin of 2 pi j / m: the DFT's one table
    sn = np.empty(m)
    for j in range(m):
        cs[j] = math.cos(2.0 * math.pi * j / m)
        sn[j] = math.sin(2.0 * math.pi * j / m)
    force = np.empty(n_h, np.complex128)
    for h in range(1, n_h + 1):
        re = 0.0
        im = 0.0
        for k in range(m):
            re += moment[k] * cs[h * k % m]
            im -= moment[k] * sn[h * k % m]
        # the one-sided amplitude of a real series; the Nyquist term once
        force[h - 1] = complex(re, im) * ((1.0 if 2 * h == m else 2.0) / m) / arm
    g = kq / math.sqrt(dp_t)
    for it in range(N_EDGE_PASSES + 1):
        out[:] = 0.0
        for h in range(1, n_h + 1):
            iw = 1j * h * omega_pitch
            imp = k_net - mass * (h * omega_pitch) ** 2 + iw * damping \
                + a_s * a_s * iw / (g + iw * c_fed) + a_s * a_s * iw / (g + iw * c_drained)
            q = g * a_s * iw * (force[h - 1] / imp) / (g + iw * c_fed)
            for k in range(m):
                out[k] += q.real * cs[h * k % m] - q.imag * sn[h * k % m]
        if it < N_EDGE_PASSES:           # the fed edge's drop is its flow over g
            g = edge_conductance(kq, dp_t, 0.5 * (out.max() - out.min()) / g)


def fed_chamber_volume(p) -> np.ndarray:
    """Volume [m^3] of the servo chamber the spool feeds from the charge node at full
    stroke: its dead volume and the full stroke's, V_0 + 2 a_s arm alpha_max
    (``highfid.circuit``: chamber 1 is smallest at x = -x_max).

    Parameters
    ----------
    p : dict of str to numpy.ndarray
        The designs' fields.

    Returns
    -------
    numpy.ndarray
    """
    return p["servo_dead_volume"] + 2.0 * p["servo_area"] * p["servo_arm"] \
        * p["pump_max_swash_angle"]


def breathing_inputs(p, q) -> dict:
    """The servo's columns of ``ripple.RIPPLE_FIELDS`` at full stroke: ``s_arm`` [m],
    ``s_area`` [m^2], ``s_knet`` [N/m], ``s_mass`` [kg], ``s_damp`` [N s/m], ``s_kq``
    [m^3.5/kg^0.5], ``s_cfed`` and ``s_cdrained`` [m^3/Pa], ``p_e`` [m] (module docstring).

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``rom_design.derived_quantities``).

    Returns
    -------
    dict of str to numpy.ndarray
    """
    b_fed = bulk_modulus_of_designs(q["p_charge"], p["bulk_modulus"], p["air_fraction"])
    b_drained = bulk_modulus_of_designs(p["case_pressure"], p["bulk_modulus"],
                                        p["air_fraction"])
    return dict(
        s_arm=p["servo_arm"], s_area=p["servo_area"],
        s_knet=p["end_stop_stiffness"] + p["servo_spring_rate"] - inertia_stiffness(p, q),
        s_mass=p["servo_mass"], s_damp=p["servo_damping"] + p["end_stop_damping"],
        s_kq=p["control_orifice_area"] * q["cq"],
        s_cfed=fed_chamber_volume(p) / b_fed,
        s_cdrained=p["servo_dead_volume"] / b_drained,
        p_e=p["pump_pivot_offset"])
