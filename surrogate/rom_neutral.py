"""The reduced model's neutral pressures (MODEL.md 4, ``neutral_pressure_{fn,rn}_psi``):
the steady balance at neutral, where the swash settles with its centring spring about
its null against the mean swivel moment (paper eq 19) and the motor creeps at the speed
the residual flow allows, or stalls below breakaway (``neutral_balance``). The pump
delivers its kinematic flow at the swash angle of the port crossings
(``swash_ripple.crossing_deficit``) less the bore leakage of the high side's chambers and
their carry-over (``carry_over_conductance``); the low side rests where the charge relief
passes the charge pump's flow (``neutral_low_side``)."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .low_side import steady_low_sides
from .rom_design import (Z, bulk_modulus_of_designs, charge_circuit, design_rows,
                         inertia_stiffness, swivel_moment)
from .swash_ripple import crossing_deficit


_NEUTRAL_FIELDS = ("arm", "k_net", "K", "x_null", "m_sw_per_dp", "m_e_per_p", "p_gauge_charge",
                   "x_max", "flow_per_tan", "g_leak", "g_carry", "g_cross", "d_m", "T_c", "T_s",
                   "w_s", "b_tot")


@njit(cache=True)
def _residual_flow(dp, arm, k_net, K, x_null, m_sw, m_e, pg_charge, x_max, flow_per_tan,
                   g_leak, g_carry, g_cross, k_null, k_swivel):
    """(swash position [m], residual pump flow less leakage [m^3/s]) at loop pressure dp:
    the spring about its null against the mean swivel moment (linear in x); the bore
    leakage of the high side, the pump chambers' carry-over (``carry_over_conductance``)
    and the swash's deficit at the port crossings (``swash_ripple.crossing_deficit``)."""
    moment = k_swivel * m_sw * dp + m_e * (pg_charge + 0.5 * dp)
    x = min(max((K * k_null * x_null - moment / arm) / k_net, 0.0), x_max)
    return x, (flow_per_tan * math.tan(x / arm) - g_leak * (pg_charge + dp)
               - (g_carry + g_cross) * dp)


@njit(cache=True)
def _neutral_kernel(P, direction, k_null, k_swivel, out_dp, out_x, out_w):
    """Steady neutral state per design (row of P, ``_NEUTRAL_FIELDS`` order).

    g(dp) = residual flow - leakage falls with dp (the swivel moment destrokes). The
    motor is stalled at the root dp0 of g if its torque there is below breakaway;
    otherwise it creeps at omega = g(dp) / d_m and dp solves d_m dp = T_f(omega) in
    (0, dp0) (bisection: the creeping branch). The equilibrium is unique, so
    ``direction`` does not enter (kept for the interface)."""
    for j in range(P.shape[0]):
        (arm, k_net, K, x_null, m_sw, m_e, pg_charge, x_max, flow_per_tan, g_leak, g_carry,
         g_cross, d_m, T_c, T_s, w_s, b_tot) = P[j]
        args = (arm, k_net, K, x_null, m_sw, m_e, pg_charge, x_max, flow_per_tan, g_leak,
                g_carry, g_cross, k_null, k_swivel)
        lo, hi = 0.0, 1e7
        if _residual_flow(lo, *args)[1] <= 0.0:
            hi = 0.0
        elif _residual_flow(hi, *args)[1] < 0.0:
            for _ in range(80):                  # stall pressure dp0: g(dp0) = 0
                mid = 0.5 * (lo + hi)
                if _residual_flow(mid, *args)[1] > 0.0:
                    lo = mid
                else:
                    hi = mid
        dp0 = hi
        if d_m * dp0 <= T_s:
            out_dp[j] = dp0
            out_x[j] = _residual_flow(dp0, *args)[0]
            out_w[j] = 0.0
            continue
        lo, hi = 0.0, dp0
        for _ in range(80):                      # creeping: d_m dp = T_f(g(dp) / d_m)
            mid = 0.5 * (lo + hi)
            w = max(_residual_flow(mid, *args)[1], 0.0) / d_m
            t_f = T_c + (T_s - T_c) * math.exp(-(w / w_s) ** 2) + b_tot * w
            if d_m * mid < t_f:
                lo = mid
            else:
                hi = mid
        dp = 0.5 * (lo + hi)
        x, g = _residual_flow(dp, *args)
        out_dp[j] = dp
        out_x[j] = x
        out_w[j] = max(g, 0.0) / d_m


def carry_over_conductance(p, q, dp):
    """Cross-port conductance [m^3/(s Pa)] of the pump's port transitions at neutral.

    A chamber of volume V that meets the high kidney at the low pressure takes V dp / B
    from it to be compressed, and gives the same back to the low kidney when it meets it
    at the high pressure: z V dp / B carried from the high side to the low one every
    revolution, whatever the stroke (MODEL.md 2, eq 8 over a revolution). At neutral the
    swash sits within 0.02 deg of zero, so V is the chamber's mid-stroke volume.

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``rom_design.derived_quantities``).
    dp : array_like
        Loop pressure difference [Pa] (the bulk modulus is taken at charge + dp / 2).

    Returns
    -------
    numpy.ndarray
        z (omega_p / 2 pi) V / B [m^3/(s Pa)].
    """
    v = p["pump_dead_volume"] + q["a_p"] * p["pump_pitch_radius"] * q["tan_amax"]
    b = bulk_modulus_of_designs(q["p_charge"] + 0.5 * dp, p["bulk_modulus"], p["air_fraction"])
    return Z * q["omega_p"] / (2.0 * math.pi) * v / b


def neutral_inputs(p, q) -> np.ndarray:
    """The per-design rows of ``_neutral_kernel`` (``_NEUTRAL_FIELDS`` order).

    The net spring rate is the centring spring less the piston inertia's negative
    stiffness z m R^2 omega^2 / (2 arm^2) (paper eq 10-12 averaged), kept at 5 % of
    the spring at least; the swivel moment per unit dp, the carry-over and the crossing
    deficit start at the Coulomb pressure T_c / d_m (at least 1e4 Pa). The kinematic
    flow per tan(alpha) is 2 z n A_p R cos(phi) cos(lap): the chambers' volume change
    between their crossings of the indexed plate's dead centres
    (``swash_ripple`` module docstring).

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``rom_design.derived_quantities``).

    Returns
    -------
    numpy.ndarray, shape (n, len(_NEUTRAL_FIELDS))
        SI rows (m, N/m, Pa, m^3/s, N m, rad/s).
    """
    arm, r, w = p["servo_arm"], p["pump_pitch_radius"], q["omega_p"]
    k_inertia = inertia_stiffness(p, q)
    dp0 = np.maximum(p["motor_coulomb_torque"] / q["d_m"], 1e4)   # lag reference [Pa]
    cols = dict(
        arm=arm, k_net=np.maximum(p["servo_spring_rate"] - k_inertia, 0.05 * p["servo_spring_rate"]),
        K=p["servo_spring_rate"], x_null=p["servo_null_offset"],
        m_sw_per_dp=swivel_moment(p, q, dp0, 0.0) / dp0,
        m_e_per_p=p["pump_pivot_offset"] * Z * q["a_p"],
        p_gauge_charge=q["p_charge"] - p["case_pressure"],
        x_max=arm * p["pump_max_swash_angle"],
        flow_per_tan=Z * q["a_p"] * 2.0 * r * w / (2.0 * math.pi)
        * np.cos(p["pump_plate_index"]) * np.cos(p["plate_lap"]), g_leak=q["g_leak"],
        g_carry=carry_over_conductance(p, q, dp0), g_cross=crossing_deficit(p, q, dp0) / dp0,
        d_m=q["d_m"], T_c=p["motor_coulomb_torque"], T_s=p["motor_breakaway_torque"],
        w_s=p["motor_stribeck_speed"], b_tot=p["motor_viscous_friction"] + q["c_slip"])
    return design_rows(cols, _NEUTRAL_FIELDS, r.shape)


_LOW_SIDE_ARGS = ("p_case", "q_charge", "cv_crack", "cv_band", "cv_area", "cv_w", "fl_shift",
                  "fl_band", "fl_area", "fl_w", "cr_set", "cr_grad", "rl_w", "cq", "dp_t")
"""``low_side.steady_low_side``'s arguments after (p_high, p_guess), by their
``rom_design.charge_circuit`` names."""


def neutral_low_side(p, q) -> np.ndarray:
    """The low side at neutral [Pa, absolute]: the charge node where its relief passes the
    charge pump's flow, less the check valve's cracking (``low_side.steady_low_side``
    with the shuttle shut: the loop's dp at neutral, a few bar, is below its shift).
    The full model's low side at two stalled neutrals of the check set v300: 16.17 and
    16.91 bar over case at 700 and 1800 rpm (the relief's setting is 16.0).

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``rom_design.derived_quantities``).

    Returns
    -------
    numpy.ndarray, shape (n,)
    """
    rest = q["p_charge"]
    c = charge_circuit(p, q)
    cols = (rest, rest, *(c[k] for k in _LOW_SIDE_ARGS))
    n = len(rest)
    P = np.ascontiguousarray(np.column_stack([np.broadcast_to(np.asarray(c, float), (n,))
                                              for c in cols]))
    out = np.empty(n)
    steady_low_sides(P, out)
    return out


MOMENT_ITERATIONS = 3
"""Fixed-point passes that evaluate the swivel moment per unit dp at the balance's own
loop pressure and swash angle (its lag grows as sqrt(dp)). On the 408 training designs
of a 400-design set (``--n 400 --seed 3``), evaluating it at the Coulomb pressure
T_c / D_m instead left a fitted RMSE of 0.12 psi (0.59 on the stalled designs); with
1, 2, 4 passes it is 0.081, 0.081, 0.080 psi (stalled 0.37-0.39), measured before the
carry-over term joined the balance (with it, 3 passes: 0.066 psi, stalled 0.32)."""


CROSSING_PASSES = 1
"""Passes that evaluate the crossing deficit per unit dp at the balance's loop pressure
(after the first at the Coulomb pressure). It changes by at most 3.4 % of itself from
1.4e5 to 1.9e5 Pa (v300's 150 boundary designs); one pass and three differ by at most
0.002 psi of neutral pressure on v300's 300 designs, and each pass costs about as much as
the rest of the balance."""


def neutral_balance(p, q, direction: int, coef: dict) -> dict:
    """Steady state at neutral after a run in ``direction`` (+1 forward, -1 reverse):
    residual swash angle [rad], motor creep speed [rad/s] and |p1 - p2| [Pa].

    The swivel moment per unit dp starts at the Coulomb pressure and is then evaluated
    at the balance's loop pressure and angle (``MOMENT_ITERATIONS``), as are the
    carry-over (and the crossing deficit in the first ``CROSSING_PASSES``). The low side
    rests at ``neutral_low_side``.

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``rom_design.derived_quantities``).
    direction : int
        +1 forward, -1 reverse (the equilibrium does not depend on it).
    coef : dict
        The coefficients; ``k_null``, ``k_swivel`` and ``k_leak`` are used [-].

    Returns
    -------
    dict of str to numpy.ndarray
        ``alpha`` [rad], ``omega_m`` [rad/s] and ``dp`` [Pa], shape (n,) each.
    """
    q = dict(q, p_charge=neutral_low_side(p, q))
    P = neutral_inputs(p, q)
    P[:, _NEUTRAL_FIELDS.index("g_leak")] *= coef.get("k_leak", 1.0)
    n = P.shape[0]
    dp, x, w = np.empty(n), np.empty(n), np.empty(n)
    j = _NEUTRAL_FIELDS.index("m_sw_per_dp")
    jc = _NEUTRAL_FIELDS.index("g_carry")
    jx = _NEUTRAL_FIELDS.index("g_cross")
    for it in range(MOMENT_ITERATIONS + 1):
        if it:
            ref = np.maximum(dp, 1e4)
            P[:, j] = swivel_moment(p, q, ref, np.tan(x / p["servo_arm"])) / ref
            P[:, jc] = carry_over_conductance(p, q, ref)
            if it <= CROSSING_PASSES:
                P[:, jx] = crossing_deficit(p, q, ref) / ref
        _neutral_kernel(P, float(direction), coef["k_null"], coef["k_swivel"], dp, x, w)
    return {"alpha": x / p["servo_arm"], "omega_m": w, "dp": dp}
