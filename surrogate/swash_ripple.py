"""The swash plate's oscillation at neutral and the flow it costs the pump at the port
crossings (paper eq 7-8, 14-15, 19; ``highfid.circuit``).

At neutral the swash sits within 0.02 deg of zero, held by the centring spring against the
mean swivel moment (``rom_design.swivel_moment``). The moment is not steady: each chamber
that meets the high kidney pushes on the plate at its arm R sin(theta), so the moment
pulses z times a revolution with an amplitude of about twice its mean, and the servo
piston follows. A chamber's delivered volume is set by the swash angle at the two instants
it crosses a dead centre: while it faces kidney B its volume changes by

    A_p [R sin(theta) - e] tan(alpha)  from entry to exit,

so the pump delivers z n A_p R [cos(phi + lap) tan(alpha_en) + cos(phi - lap) tan(alpha_ex)]
(phi the plate index; 2 z n A_p R tan(alpha) for a steady plate), and the moment's pulse
at every crossing leaves the plate below its mean angle there. Measured in the full model
at four stalled designs of the check set v300 (two revolutions resolved at 1/3600 of a
revolution): the angle at the crossings is 0.895, 0.908 and 0.923 of the mean at 700 rpm,
0.994 at 1800 rpm; the delivered flow is the kinematic flow at the crossings to 0.2 %.

The plate's response is linear: per harmonic k omega of the moment, the servo piston's
impedance (``servo_impedance``) is its spring (less the pistons' inertia), mass and
damper, and the two servo chambers, which at neutral the spool drains to case through its
metering edges: each is a compliance B a_s^2 / V in series with the edge's laminar
resistance (``highfid.orifice.orifice_flow`` below its transition pressure), a Maxwell
element. With them, the full model's own moment gives its angle at the crossings to 4
digits; without them, 0.912 instead of 0.895. The moment comes from the reduced model's
transition profile (``transition_lag.transition_fraction``) summed over the z chambers.
"""
from __future__ import annotations

import math

import numpy as np

from .rom_design import Z, bulk_modulus_of_designs, inertia_stiffness, lag_k
from .transition_lag import transition_fraction, transition_lag

N_GRID = 512
"""Samples of a chamber's pressure profile over a revolution. The crossing deficit of the
four stalled v300 designs changes by under 0.6 % from 720 to 2880 samples."""


def servo_impedance(p, q, omega) -> np.ndarray:
    """Complex impedance [N/m] of the swash's servo piston at angular frequency ``omega``
    (paper eq 19 linearised about neutral): force on the piston over its displacement.

    K_net - M omega^2 + i c omega + 2 k_h i omega tau / (1 + i omega tau), with K_net the
    centring spring less the pistons' inertia (``rom_neutral.neutral_inputs``), and each
    servo chamber (volume V at mid-stroke, case pressure, so B is the aerated oil's there)
    a stiffness k_h = B a_s^2 / V in series with its drain edge's laminar conductance
    G = A_edge Cd sqrt(2 / rho) / sqrt(dp_t): tau = V / (B G).

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``rom_design.derived_quantities``).
    omega : numpy.ndarray, shape (n, m)
        Angular frequencies [rad/s], a row per design.

    Returns
    -------
    numpy.ndarray, complex, shape (n, m)

    Examples
    --------
    At zero frequency only the net spring holds; far above 1 / tau each chamber adds its
    compliance's stiffness: the chambers then stand closed.

    >>> from surrogate.rom_design import derived_quantities, params_of_designs
    >>> p = params_of_designs([], np.zeros((1, 0)))
    >>> z = servo_impedance(p, derived_quantities(p), np.array([[0.0, 1e9]]))
    >>> bool(z[0, 0].real == p["servo_spring_rate"][0] - inertia_stiffness(p, derived_quantities(p))[0])
    True
    """
    k_net = (p["servo_spring_rate"] - inertia_stiffness(p, q))[:, None]
    volume = p["servo_dead_volume"] + p["servo_area"] * p["servo_arm"] * p["pump_max_swash_angle"]
    b = bulk_modulus_of_designs(p["case_pressure"], p["bulk_modulus"], p["air_fraction"])
    g = p["control_orifice_area"] * q["cq"] / np.sqrt(p["orifice_transition_pressure"])
    k_h = (b * p["servo_area"] ** 2 / volume)[:, None]
    tau = (volume / (b * g))[:, None]
    iw = 1j * omega
    return (k_net + p["servo_mass"][:, None] * iw * iw + p["servo_damping"][:, None] * iw
            + 2.0 * k_h * iw * tau / (1.0 + iw * tau))


def pressure_profile(p, q, dp, theta) -> np.ndarray:
    """Fraction (0..1) of the loop's dp over the low side in a pump chamber at chamber
    angle ``theta`` [rad] at neutral: it meets kidney B (the high side) at
    pi/2 + phi + lap and rises through the notch (``transition_fraction``), leaves it at
    3 pi/2 + phi - lap and falls after meeting kidney A at 3 pi/2 + phi + lap.

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities.
    dp : numpy.ndarray, shape (n,)
        Loop pressure difference [Pa].
    theta : numpy.ndarray, shape (m,)
        Chamber angles [rad].

    Returns
    -------
    numpy.ndarray, shape (n, m)
    """
    lap = np.asarray(p["plate_lap"], float)
    v = p["pump_dead_volume"] + q["a_p"] * p["pump_pitch_radius"] * q["tan_amax"]
    k = lag_k(p, q, v, q["omega_p"], q["p_charge"] + 0.5 * dp)
    opening = (p["notch_area"], p["notch_length"], p["kidney_area"], q["half_port"])
    u = theta[None, :] - (0.5 * math.pi + p["pump_plate_index"] + lap)[:, None]
    u = np.where(u < 0.0, u + 2.0 * math.pi, u)   # theta in [0, 2 pi), the entry in (0, pi)
    on_b = u < (math.pi - 2.0 * lap)[:, None]
    past = np.where(on_b, u, u - math.pi)   # past the notch tip of the kidney it meets
    out = np.where(on_b | (past < 0.0), 1.0, 0.0)    # settled high on B or trapped after it
    # the transitions, through the notch: the chamber's volume is the same at both (the
    # swash at zero), so one law serves both steps; only the angles before a step
    # completes are evaluated (a few % of a revolution)
    busy = (past >= 0.0) & (past < transition_lag(k, dp, *opening)[:, None])
    row = np.nonzero(busy)[0]
    done = transition_fraction(past[busy], k[row], dp[row], *(np.asarray(a)[row] for a in opening))
    out[busy] = np.where(on_b[busy], done, 1.0 - done)
    return out


def crossing_deficit(p, q, dp) -> np.ndarray:
    """Flow [m^3/s] the swash's oscillation takes from the pump's kinematic delivery at
    neutral (module docstring): z n A_p R [cos(phi + lap) d_en + cos(phi - lap) d_ex],
    d the swash angle's deviation from its mean [rad] at the chambers' entry to and exit
    from kidney B. Positive: less delivered. Linear in dp but for the transition's shape.

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``rom_design.derived_quantities``).
    dp : numpy.ndarray, shape (n,)
        Loop pressure difference [Pa].

    Returns
    -------
    numpy.ndarray, shape (n,)
    """
    dp = np.asarray(dp, float)
    theta = np.arange(N_GRID) * (2.0 * math.pi / N_GRID)
    r, e = p["pump_pitch_radius"][:, None], p["pump_pivot_offset"][:, None]
    arm = p["servo_arm"]
    one = pressure_profile(p, q, dp, theta) * (r * np.sin(theta)[None, :] - e)
    # the z chambers' moment has only the harmonics m z of one chamber's, z times as large
    harm = np.arange(Z, N_GRID // 2, Z)
    moment = Z * (q["a_p"] * dp)[:, None] * np.fft.rfft(one, axis=1)[:, harm]
    angle = moment / (arm * arm)[:, None] / servo_impedance(p, q, harm[None, :] * q["omega_p"][:, None])

    def deviation(at):
        return 2.0 / N_GRID * np.real((angle * np.exp(1j * harm[None, :] * at[:, None])).sum(axis=1))

    phi, lap = p["pump_plate_index"], p["plate_lap"]
    d_en = deviation(0.5 * math.pi + phi + lap)
    d_ex = deviation(1.5 * math.pi + phi - lap)
    n_rev = q["omega_p"] / (2.0 * math.pi)
    return -Z * n_rev * q["a_p"] * p["pump_pitch_radius"] * (np.cos(phi + lap) * d_en
                                                              + np.cos(phi - lap) * d_ex)
