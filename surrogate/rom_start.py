"""The reduced model's starting torque (MODEL.md 4, ``starting_torque_nm``): a lumped ODE
on a fixed step, compiled: the swash servo stroking at the rate its 4-way valve's
orifices allow against spring, friction and swivel moment; two side volumes with bore
leakage, IPOR reliefs and check valves holding them at charge pressure; the motor shaft
with flywheel and breakaway friction (``starting_torque``)."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from highfid.fluid import bulk_modulus as fluid_bulk_modulus
from highfid.scenarios import START_RUN_S, STROKE_STEP_S
from highfid.smooth import SMOOTHING

from .rom_design import Z, design_rows, inertia_stiffness, swivel_moment


_START_FIELDS = ("tan_scale", "x_max", "arm", "K", "x_null", "c_servo", "A_s",
                 "cq_av", "y_full", "d_m", "J", "T_c", "T_s", "w_s",
                 "b_m", "c_slip", "g_leak", "p_case", "v_side", "b_liq", "eps", "p_floor",
                 "p_ipor", "g_ipor", "m_sw_per_dp", "m_inertia_per_x",
                 "q_cp", "p_cr", "g_cr", "cq_af", "p_shift", "shift_band")


@njit(cache=True)
def _servo_speed(drive, c_servo, a):
    """Quasi-steady servo speed [m/s]: drive = c v + a v^2 (damping and the two metering
    orifices of the 4-way valve in series, supply A_v y and drain A_v); 0 without drive."""
    if drive <= 0.0:
        return 0.0
    return 2.0 * drive / (c_servo + math.sqrt(c_servo * c_servo + 4.0 * a * drive))


@njit(cache=True)
def _charge_balance(pc, q_cp, p_case, p_cr, g_cr, A_s, c_servo, a, f_res, p_low_free, c_low):
    """Net flow into the charge node [m^3/s] at pressure ``pc`` and its derivative."""
    f = q_cp
    df = 0.0
    if pc - p_case > p_cr:
        f -= g_cr * (pc - p_case - p_cr)
        df -= g_cr
    drive = A_s * (pc - p_case) - f_res
    if drive > 0.0:
        root = math.sqrt(c_servo * c_servo + 4.0 * a * drive)
        v = 2.0 * drive / (c_servo + root)
        f -= A_s * v
        df -= A_s * A_s / root                 # dv/d(drive) = 1 / sqrt(c^2 + 4 a drive)
    if pc > p_low_free:
        f -= c_low * (pc - p_low_free)
        df -= c_low
    return f, df


@njit(cache=True)
def _charge_pressure(pc0, q_cp, p_case, p_cr, g_cr, A_s, c_servo, a, f_res, p_low_free,
                     c_low, p_hi):
    """Charge node pressure [Pa, abs] that balances its flows (quasi-static: the node's
    0.1 L settles in a fraction of a millisecond): the charge pump's delivery against the
    relief (above cracking), the servo's supply (the quasi-steady stroking speed) and the
    check valve's make-up of the low side up to the charge pressure. All of them rise
    with the pressure, so the balance is unique: Newton from the last step's pressure,
    kept inside its bracket."""
    lo, hi = p_case, p_hi
    pc = min(max(pc0, lo), hi)
    for _ in range(30):
        f, df = _charge_balance(pc, q_cp, p_case, p_cr, g_cr, A_s, c_servo, a, f_res,
                                p_low_free, c_low)
        if f > 0.0:
            lo = pc
        else:
            hi = pc
        step = -f / df if df < 0.0 else 0.5 * (hi - lo)
        new = pc + step
        if not (lo < new < hi):
            new = 0.5 * (lo + hi)
        if abs(new - pc) < 1.0:
            return new
        pc = new
    return pc


@njit(cache=True)
def _start_kernel(P, k_servo, k_cap, k_swivel, t_end, t0, t1, out):
    """Peak |motor torque| [N m] of the start from rest, one design per row of P.

    States: servo position, the two side pressures (compressible volumes with bore
    leakage, the IPOR reliefs venting across, the loop-flushing shuttle draining the low
    side), the motor speed (flywheel, breakaway friction) and, quasi-static, the charge
    node (``_charge_pressure``): at low pump speed the charge pump cannot feed the servo,
    the flushing and the low side's make-up at its relief pressure, the charge pressure
    sags and the swash strokes slower (the start torque grows faster than the pump
    speed). The run stops once the torque has fallen below STOP_FRACTION of its peak a
    hydraulic period after it.
    """
    for j in range(P.shape[0]):
        (tan_scale, x_max, arm, K, x_null, c_servo, A_s, cq_av, y_full, d_m, J, T_c, T_s,
         w_s, b_m, c_slip, g_leak, p_case, v_side, b_liq, eps, p_floor, p_ipor, g_ipor,
         m_sw_per_dp, m_in_per_x, q_cp, p_cr, g_cr, cq_af, p_shift, shift_band) = P[j]
        vol = k_cap * v_side
        wn = d_m * math.sqrt(2.0 * b_liq / (vol * J))
        dt = min(START_MAX_STEP_S, 0.1 / wn)
        n = int(t_end / dt) + 1
        period = 2.0 * math.pi / wn
        p_charge = p_case + p_cr
        p_hi = p_charge + q_cp / g_cr + 1e5
        x = 0.0
        p1 = p_charge
        p2 = p_charge
        pc = p_charge
        w = 0.0
        stuck = True
        peak = 0.0
        t_peak = 0.0
        a_quad0 = A_s * A_s * A_s / (cq_av * cq_av)
        for s in range(n):
            t = s * dt
            y = y_full * min(max((t - t0) / (t1 - t0), 0.0), 1.0)
            a = a_quad0 * (1.0 + 1.0 / (y * y)) if y > 1e-6 else 1e300
            dp12 = p1 - p2
            f_res = K * (x - x_null) + k_swivel * m_sw_per_dp * dp12 / arm - m_in_per_x * x
            q_pump = tan_scale * math.tan(x / arm)
            # sides: leakage and IPOR implicit (piecewise linear), flushing from the low one
            b1, _ = fluid_bulk_modulus(p1, b_liq, eps, p_floor)
            g1 = dt * b1 / vol
            rhs1 = p1 + g1 * (q_pump - d_m * w + g_leak * p_case)
            p1n = rhs1 / (1.0 + g1 * g_leak)
            if p1n - p_case - p_ipor > 0.0:   # cracks against case, vents into side 2
                p1n = (rhs1 + g1 * g_ipor * (p_case + p_ipor)) / (1.0 + g1 * (g_leak + g_ipor))
            shift = min(max((dp12 - p_shift) / shift_band, 0.0), 1.0)
            q_fl = shift * cq_af * math.sqrt(max(p2 - p_case, 0.0))
            b2, _ = fluid_bulk_modulus(p2, b_liq, eps, p_floor)
            g2 = dt * b2 / vol
            rhs2 = p2 + g2 * (-q_pump + d_m * w + g_leak * p_case - q_fl)
            p2n = rhs2 / (1.0 + g2 * g_leak)
            if p2n - p_case - p_ipor > 0.0:
                p2n = (rhs2 + g2 * g_ipor * (p_case + p_ipor)) / (1.0 + g2 * (g_leak + g_ipor))
            # charge node, then the check valve holds the low side at it
            pc = _charge_pressure(pc, q_cp, p_case, p_cr, g_cr, A_s, c_servo, a, f_res,
                                  min(p1n, p2n), vol / (b2 * dt), p_hi)
            if x < x_max:
                v = _servo_speed(A_s * (pc - p_case) - f_res, c_servo, a)
                x = min(x + k_servo * v * dt, x_max)
            p1 = max(p1n, pc)
            p2 = max(p2n, pc)
            t_h = d_m * (p1 - p2)
            # shaft with breakaway (Karnopp stick)
            if stuck:
                if abs(t_h) > T_s:
                    stuck = False
                else:
                    w = 0.0
            if not stuck:
                sgn = 1.0 if w > 0.0 else (-1.0 if w < 0.0 else (1.0 if t_h > 0 else -1.0))
                fr = T_c + (T_s - T_c) * math.exp(-(w / w_s) ** 2)
                wn_ = w + dt / J * (t_h - (c_slip + b_m) * w - sgn * fr)
                if wn_ * sgn < 0.0:
                    wn_ = 0.0
                    stuck = abs(t_h) <= T_s
                w = wn_
            tq = abs(t_h - c_slip * w)
            if tq > peak:
                peak = tq
                t_peak = t
            elif t > t_peak + period and tq < STOP_FRACTION * peak:
                break
        out[j] = peak

STOP_FRACTION = 0.5
"""The start ends (in the reduced model) once the torque is below this fraction of its
peak a hydraulic period after the peak."""

START_MAX_STEP_S = 1e-3
"""Largest step [s] of the start's lumped ODE (at most a tenth of a radian of its
hydraulic mode); the side pressures and the relief are implicit, the charge node
algebraic, so nothing faster needs resolving."""


def start_inputs(p, q) -> np.ndarray:
    """The per-design rows of ``_start_kernel`` (``_START_FIELDS`` order).

    The solenoid's command as a fraction of its span, y = (I - I_threshold) /
    (I_full - I_threshold) in [0, 1]; the swivel moment per unit dp at full-stroke
    timing (``rom_design.swivel_moment`` at 1 MPa); the piston inertia's stiffness
    z m R^2 omega^2 / (2 arm^2); the charge pump's flow D_c omega_p / (2 pi).

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``rom_design.derived_quantities``).

    Returns
    -------
    numpy.ndarray, shape (n, len(_START_FIELDS))
        SI rows (m, N/m, Pa, m^3/s, N m, kg m^2, rad/s).
    """
    r_p, a_p = p["pump_pitch_radius"], q["a_p"]
    span = p["solenoid_full_current"] - p["solenoid_threshold_current"]
    y_full = np.clip((p["stroke_current"] - p["solenoid_threshold_current"])
                     / np.maximum(span, 1e-9), 0.0, 1.0)
    # mean swivel moment per unit dp at full-stroke timing, toward neutral
    unit = swivel_moment(p, q, np.full_like(r_p, 1e6), q["tan_amax"]) / 1e6
    cols = dict(
        tan_scale=Z * a_p * 2.0 * r_p * q["omega_p"] / (2.0 * math.pi),
        x_max=p["servo_arm"] * p["pump_max_swash_angle"], arm=p["servo_arm"],
        K=p["servo_spring_rate"], x_null=p["servo_null_offset"],
        c_servo=p["servo_damping"], A_s=p["servo_area"],
        cq_av=q["cq"] * p["control_orifice_area"], y_full=y_full,
        d_m=q["d_m"], J=p["motor_inertia"], T_c=p["motor_coulomb_torque"],
        T_s=p["motor_breakaway_torque"], w_s=p["motor_stribeck_speed"],
        b_m=p["motor_viscous_friction"], c_slip=q["c_slip"], g_leak=q["g_leak"],
        p_case=p["case_pressure"], v_side=q["v_side"],
        b_liq=p["bulk_modulus"], eps=p["air_fraction"], p_floor=SMOOTHING.vacuum_floor_pa,
        p_ipor=p["ipor_pressure"], g_ipor=p["ipor_gradient"], m_sw_per_dp=unit,
        m_inertia_per_x=inertia_stiffness(p, q),
        q_cp=p["charge_displacement"] * q["omega_p"] / (2.0 * math.pi),
        p_cr=p["charge_relief_pressure"], g_cr=p["charge_relief_gradient"],
        cq_af=q["cq"] * p["flushing_area"], p_shift=p["shuttle_shift_pressure"],
        shift_band=p["shuttle_band"])
    return design_rows(cols, _START_FIELDS, r_p.shape)


NO_RELIEF_PA = 1e10
"""IPOR setting [Pa] of a start that no relief holds (10 GPa, beyond any loop pressure):
``starting_torque(..., relief=False)``."""


def starting_torque(p, q, coef, relief: bool = True) -> np.ndarray:
    """Peak |motor torque| [N m] of the start from rest (MODEL.md 4,
    ``starting_torque_nm``): the lumped ODE of ``_start_kernel`` over ``START_RUN_S``,
    the stroke command ramped over ``STROKE_STEP_S`` (``highfid.scenarios``).

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``rom_design.derived_quantities``).
    coef : dict
        The coefficients; ``k_servo``, ``k_cap`` and ``k_swivel`` are used [-].
    relief : bool
        False: the IPOR reliefs set at ``NO_RELIEF_PA``, the torque the start would
        reach if no relief held it (how far a design is from the relief's cap, the
        kink of the starting torque).

    Returns
    -------
    numpy.ndarray, shape (n,)
        The peak torque [N m].
    """
    P = start_inputs(p, q)
    if not relief:
        P[:, _START_FIELDS.index("p_ipor")] = NO_RELIEF_PA
    out = np.empty(P.shape[0])
    _start_kernel(P, coef["k_servo"], coef["k_cap"], coef["k_swivel"], START_RUN_S,
                  STROKE_STEP_S[0], STROKE_STEP_S[1], out)
    return out
