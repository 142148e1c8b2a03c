"""Mean-value reduced model of the closed-loop HST: the CTQs of MODEL.md 4 in microseconds.

The piston-resolved simulator is averaged over a shaft revolution: pump and motor
become displacements with bore leakage, the loop becomes two lumped compressible sides
fed by the charge circuit through check valves, the swash servo a spring, a friction
and the mean swivel moment, the motor shaft a flywheel with breakaway friction. Per
scenario of MODEL.md 4:

* ``neutral_pressure_{fn,rn}_psi`` (steady balance at neutral): after the destroke the
  swash settles where its centring spring balances the mean swivel moment (no dry
  friction on the swash, ``highfid.swash_control``):

      K (x - k_null x_null) + M_sw / arm - M_inertia / arm = 0          (paper eq 19)

  with the mean swivel moment of the pressure transitions (``swivel_moment``, paper
  eq 14-15 averaged) and of the piston inertia. The residual pump flow (less bore
  leakage) turns the motor at a creep speed, and the loop pressure is what the motor
  friction at that speed needs (Coulomb + Stribeck + viscous + slipper drag, eq 24, 32):
  dp = 2 pi T_f(omega_m) / D_m. Solved by fixed-point iteration (dp enters the moments
  and the leakage).
* ``starting_torque_nm`` (lumped ODE, fixed step, compiled): swash servo stroking at
  the rate its 4-way valve's orifices allow against spring, friction and swivel
  moment; two side volumes with bore leakage, IPOR reliefs (linear gradient) and check
  valves holding them at charge pressure; motor shaft with flywheel and breakaway
  friction. The CTQ is the peak |motor torque| = |D_m dp / 2 pi - slipper drag|.
* ``torque_ripple_pct`` (``ripple``, compiled): one chamber per machine carried through
  its port transitions between kidneys at the loop pressures (the simulator's area,
  orifice, volume and fluid laws), the motor torque and the flows summed over the 9
  pistons, the high side's pulsation from the pump's and the motor's flow waveforms,
  and the per-revolution peak-to-peak averaged over the pump's relative phase.

Fitted coefficients (``COEFFICIENTS``; ``scipy.optimize.least_squares`` on the training
designs, one group per scenario): ``k_null`` and ``k_swivel`` (neutral),
``k_servo`` and ``k_cap`` (start), ``k_line`` and ``k_motor`` (ripple). Unfitted values
are the physical defaults (1).
"""
from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
from numba import njit
from scipy.optimize import least_squares

from highfid.fluid import bulk_modulus as fluid_bulk_modulus
from highfid.params import PSI, Z_PISTONS, Params
from highfid.piston import bore_leakage_conductance
from highfid.scenarios import START_RUN_S, STROKE_STEP_S
from highfid.smooth import SMOOTHING
from highfid.valve_plate import kidney_half_span

from . import ripple as R
from .base import Surrogate
from .data import CTQS

Z = Z_PISTONS

# name: (unfitted value, lower bound, upper bound, meaning)
COEFFICIENTS = {
    "k_null": (1.0, 0.1, 3.0, "multiplier on the centring spring's mechanical null offset"),
    "k_swivel": (1.0, 0.0, 10.0, "multiplier on the mean swivel moment of the port transitions"),
    "k_servo": (1.0, 0.1, 5.0, "multiplier on the orifice-limited servo stroking rate"),
    "k_cap": (1.0, 0.3, 3.0, "multiplier on the lumped side volume (compliance)"),
    "k_line": (1.0, 0.0, 10.0, "weight of the high-side pressure pulsation in the ripple"),
    "k_motor": (1.0, 0.3, 3.0, "factor on the motor's own torque ripple (its resolved port "
                "transitions at fixed kidney pressures)"),
}
GROUPS = {
    "neutral": (("k_null", "k_swivel"), ("neutral_pressure_fn_psi", "neutral_pressure_rn_psi")),
    "start": (("k_servo", "k_cap"), ("starting_torque_nm",)),
    "ripple": (("k_line", "k_motor"), ("torque_ripple_pct",)),
}


def default_coefficients() -> dict:
    return {k: v[0] for k, v in COEFFICIENTS.items()}


# --- parameters of a batch of designs ------------------------------------------------
def design_params(names, X: np.ndarray, derived=(), base: dict | None = None) -> dict:
    """Every Params field as an array over the designs: ``base`` values (default
    ``Params.nominal()``), overridden by the design columns, then the derived rules."""
    n = X.shape[0]
    base = base if base is not None else Params.nominal().to_dict()
    p = {k: np.full(n, float(v)) for k, v in base.items()}
    for j, name in enumerate(names):
        p[name] = X[:, j].astype(float)
    for rule in derived:
        v = rule["factor"] * p[rule["source"]]
        if "floor" in rule:
            v = np.maximum(v, rule["floor"])
        p[rule["name"]] = v
    p["motor_breakaway_torque"] = np.maximum(p["motor_breakaway_torque"], p["motor_coulomb_torque"])
    return p


@njit(cache=True)
def _bulk_array(p_abs, b_liquid, eps0, p_floor):
    out = np.empty(p_abs.size)
    for i in range(p_abs.size):
        out[i] = fluid_bulk_modulus(p_abs[i], b_liquid[i], eps0[i], p_floor)[0]
    return out


def bulk_modulus(p_abs, b_liquid, eps0):
    """Effective bulk modulus [Pa] of oil with free air: ``highfid.fluid.bulk_modulus``
    (the same law as the full model) over arrays of designs."""
    p_abs, b_liquid, eps0 = np.broadcast_arrays(*(np.asarray(v, float) for v in
                                                  (p_abs, b_liquid, eps0)))
    shape = p_abs.shape
    return _bulk_array(np.ascontiguousarray(p_abs).ravel(), np.ascontiguousarray(b_liquid).ravel(),
                       np.ascontiguousarray(eps0).ravel(), SMOOTHING.vacuum_floor_pa).reshape(shape)


def derived_quantities(p: dict) -> dict:
    """Geometry, conductances and loss coefficients the three models share (SI)."""
    q = {}
    q["a_p"] = math.pi * p["pump_piston_diameter"] ** 2 / 4.0
    q["a_m"] = math.pi * p["motor_piston_diameter"] ** 2 / 4.0
    q["tan_amax"] = np.tan(p["pump_max_swash_angle"])
    q["tan_b"] = np.tan(p["motor_swash_angle"])
    q["D_p"] = Z * q["a_p"] * 2.0 * p["pump_pitch_radius"] * q["tan_amax"]
    q["d_m"] = Z * q["a_m"] * 2.0 * p["motor_pitch_radius"] * q["tan_b"] / (2.0 * math.pi)
    q["omega_p"] = p["pump_speed_rpm"] * 2.0 * math.pi / 60.0
    g = lambda d, h, L: math.pi * d * h ** 3 / (12.0 * p["viscosity"] * L)  # noqa: E731
    q["g_leak"] = 0.5 * Z * (g(p["pump_piston_diameter"], p["pump_piston_clearance"],
                                p["pump_piston_length"])
                             + g(p["motor_piston_diameter"], p["motor_piston_clearance"],
                                 p["motor_piston_length"]))   # one side's chambers to case
    q["c_slip"] = Z * p["motor_pitch_radius"] * p["viscosity"] * p["motor_pitch_radius"] * \
        math.pi * (p["slipper_outer_radius"] ** 2 - p["slipper_inner_radius"] ** 2) / \
        p["slipper_film"]
    q["p_charge"] = p["case_pressure"] + p["charge_relief_pressure"]
    vp = p["pump_dead_volume"] + q["a_p"] * p["pump_pitch_radius"] * q["tan_amax"]
    vm = p["motor_dead_volume"] + q["a_m"] * p["motor_pitch_radius"] * q["tan_b"]
    q["v_side"] = p["line_volume"] + 0.5 * Z * (vp + vm)
    q["cq"] = p["orifice_cd"] * np.sqrt(2.0 / p["fluid_density"])
    q["half_port"] = 0.5 * p["cylinder_port_width"]
    return q


def lag_k(p, q, volume, omega, p_mean):
    """k = B Cd sqrt(2/rho) / (V omega) of a port transition (``ripple``)."""
    b = bulk_modulus(p_mean, p["bulk_modulus"], p["air_fraction"])
    return b * q["cq"] / (volume * np.maximum(np.abs(omega), 1e-6))


def swivel_moment(p, q, dp, tan_a):
    """Mean swivel moment [N m] of the pressure transitions, toward the neutral angle.

    Averaging eq (14-15) over a revolution with the high-pressure arc shifted by the lags
    d_r, d_d of its compression and decompression (plus indexing and lap) gives
    M = z A_p R dp (sin(d_r + s) + sin(d_d + s)) / (2 pi); a pivot offset e adds
    -e z A_p (p_mean - p_case) in the sense of increasing angle (sign of stroke below).
    """
    start = p["pump_plate_index"] + p["plate_lap"]
    a_p, r = q["a_p"], p["pump_pitch_radius"]
    v_big = p["pump_dead_volume"] + a_p * r * (q["tan_amax"] + np.abs(tan_a))
    v_small = p["pump_dead_volume"] + a_p * r * np.maximum(q["tan_amax"] - np.abs(tan_a), 0.0)
    pm = q["p_charge"] + 0.5 * dp
    args = (dp, p["notch_area"], p["notch_length"], p["kidney_area"], q["half_port"])
    lag_r = R.transition_lag(lag_k(p, q, v_big, q["omega_p"], pm), *args)
    lag_d = R.transition_lag(lag_k(p, q, v_small, q["omega_p"], pm), *args)
    return Z * a_p * r * dp * (np.sin(lag_r + start) + np.sin(lag_d + start)) / (2.0 * math.pi)


# --- neutral pressure: steady balance at neutral ----------------------------------------
def motor_friction(p, omega):
    """Steady motor friction torque [N m] at speed omega >= 0 (Stribeck curve, eq 32)."""
    return p["motor_coulomb_torque"] + (p["motor_breakaway_torque"] - p["motor_coulomb_torque"]) \
        * np.exp(-(omega / p["motor_stribeck_speed"]) ** 2) + p["motor_viscous_friction"] * omega


_NEUTRAL_FIELDS = ("arm", "k_net", "K", "x_null", "m_sw_per_dp", "m_e_per_p", "p_gauge_charge",
                   "x_max", "flow_per_tan", "g_leak", "d_m", "T_c", "T_s", "w_s", "b_tot")


@njit(cache=True)
def _residual_flow(dp, arm, k_net, K, x_null, m_sw, m_e, pg_charge, x_max, flow_per_tan,
                   g_leak, k_null, k_swivel):
    """(swash position [m], residual pump flow less leakage [m^3/s]) at loop pressure dp:
    the spring about its null against the mean swivel moment (linear in x)."""
    moment = k_swivel * m_sw * dp + m_e * (pg_charge + 0.5 * dp)
    x = min(max((K * k_null * x_null - moment / arm) / k_net, 0.0), x_max)
    return x, flow_per_tan * math.tan(x / arm) - g_leak * (pg_charge + dp)


@njit(cache=True)
def _neutral_kernel(P, direction, k_null, k_swivel, out_dp, out_x, out_w):
    """Steady neutral state per design (row of P, ``_NEUTRAL_FIELDS`` order).

    g(dp) = residual flow - leakage falls with dp (the swivel moment destrokes). The
    motor is stalled at the root dp0 of g if its torque there is below breakaway;
    otherwise it creeps at omega = g(dp) / d_m and dp solves d_m dp = T_f(omega) in
    (0, dp0) (bisection: the creeping branch). The equilibrium is unique, so
    ``direction`` does not enter (kept for the interface)."""
    for j in range(P.shape[0]):
        (arm, k_net, K, x_null, m_sw, m_e, pg_charge, x_max, flow_per_tan, g_leak, d_m,
         T_c, T_s, w_s, b_tot) = P[j]
        args = (arm, k_net, K, x_null, m_sw, m_e, pg_charge, x_max, flow_per_tan, g_leak,
                k_null, k_swivel)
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


def neutral_inputs(p, q) -> np.ndarray:
    arm, r, w = p["servo_arm"], p["pump_pitch_radius"], q["omega_p"]
    k_inertia = Z * p["pump_piston_mass"] * r * r * w * w / (2.0 * arm * arm)   # N/m
    dp0 = np.maximum(p["motor_coulomb_torque"] / q["d_m"], 1e4)   # lag reference [Pa]
    cols = dict(
        arm=arm, k_net=np.maximum(p["servo_spring_rate"] - k_inertia, 0.05 * p["servo_spring_rate"]),
        K=p["servo_spring_rate"], x_null=p["servo_null_offset"],
        m_sw_per_dp=swivel_moment(p, q, dp0, 0.0) / dp0,
        m_e_per_p=p["pump_pivot_offset"] * Z * q["a_p"],
        p_gauge_charge=q["p_charge"] - p["case_pressure"],
        x_max=arm * p["pump_max_swash_angle"],
        flow_per_tan=Z * q["a_p"] * 2.0 * r * w / (2.0 * math.pi), g_leak=q["g_leak"],
        d_m=q["d_m"], T_c=p["motor_coulomb_torque"], T_s=p["motor_breakaway_torque"],
        w_s=p["motor_stribeck_speed"], b_tot=p["motor_viscous_friction"] + q["c_slip"])
    return _rows(cols, _NEUTRAL_FIELDS, r.shape)


def _rows(cols, fields, shape) -> np.ndarray:
    return np.ascontiguousarray(np.column_stack([np.broadcast_to(cols[k], shape)
                                                 for k in fields]), float)


def neutral_balance(p, q, direction: int, coef: dict) -> dict:
    """Steady state at neutral after a run in ``direction`` (+1 forward, -1 reverse):
    residual swash angle [rad], motor creep speed [rad/s] and |p1 - p2| [Pa]."""
    P = neutral_inputs(p, q)
    n = P.shape[0]
    dp, x, w = np.empty(n), np.empty(n), np.empty(n)
    _neutral_kernel(P, float(direction), coef["k_null"], coef["k_swivel"], dp, x, w)
    return {"alpha": x / p["servo_arm"], "omega_m": w, "dp": dp}


# --- starting torque: lumped ODE ---------------------------------------------------------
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
            if p1n - p2 - p_ipor > 0.0:   # vents into side 2
                p1n = (rhs1 + g1 * g_ipor * (p2 + p_ipor)) / (1.0 + g1 * (g_leak + g_ipor))
            shift = min(max((dp12 - p_shift) / shift_band, 0.0), 1.0)
            q_fl = shift * cq_af * math.sqrt(max(p2 - p_case, 0.0))
            b2, _ = fluid_bulk_modulus(p2, b_liq, eps, p_floor)
            g2 = dt * b2 / vol
            rhs2 = p2 + g2 * (-q_pump + d_m * w + g_leak * p_case - q_fl)
            p2n = rhs2 / (1.0 + g2 * g_leak)
            if p2n - p1 - p_ipor > 0.0:
                p2n = (rhs2 + g2 * g_ipor * (p1 + p_ipor)) / (1.0 + g2 * (g_leak + g_ipor))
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
    """The per-design rows of ``_start_kernel`` (``_START_FIELDS`` order)."""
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
        m_inertia_per_x=Z * p["pump_piston_mass"] * r_p * r_p * q["omega_p"] ** 2
        / (2.0 * p["servo_arm"] ** 2),
        q_cp=p["charge_displacement"] * q["omega_p"] / (2.0 * math.pi),
        p_cr=p["charge_relief_pressure"], g_cr=p["charge_relief_gradient"],
        cq_af=q["cq"] * p["flushing_area"], p_shift=p["shuttle_shift_pressure"],
        shift_band=p["shuttle_band"])
    return _rows(cols, _START_FIELDS, r_p.shape)


def starting_torque(p, q, coef) -> np.ndarray:
    P = start_inputs(p, q)
    out = np.empty(P.shape[0])
    _start_kernel(P, coef["k_servo"], coef["k_cap"], coef["k_swivel"], START_RUN_S,
                  STROKE_STEP_S[0], STROKE_STEP_S[1], out)
    return out


# --- torque ripple -------------------------------------------------------------------------
def ripple_inputs(p, q) -> np.ndarray:
    """Per-design rows of ``ripple.RIPPLE_FIELDS`` at steady full stroke and the load
    pressure: the low side at charge pressure, the motor at the speed the pump's flow
    less the bore leakage gives it."""
    dp = p["load_pressure_psi"] * PSI
    p_low = q["p_charge"]
    b_line = bulk_modulus(p_low + 0.5 * dp, p["bulk_modulus"], p["air_fraction"])
    q_pump = q["D_p"] * q["omega_p"] / (2.0 * math.pi)
    leak = q["g_leak"] * (p_low + dp - p["case_pressure"])
    omega_m = np.maximum(q_pump - leak, 1e-3 * q_pump) / q["d_m"]
    gl = lambda m: bore_leakage_conductance(p[m + "_piston_diameter"],  # noqa: E731
                                            p[m + "_piston_clearance"],
                                            p[m + "_piston_length"], p["viscosity"])
    cols = dict(
        dp=dp, p_low=p_low, p_case=p["case_pressure"], b_liquid=p["bulk_modulus"],
        air_fraction=p["air_fraction"], cq=q["cq"], dp_t=p["orifice_transition_pressure"],
        a_kidney=p["kidney_area"], half_port=q["half_port"],
        half_span=kidney_half_span(q["half_port"], p["notch_length"], p["plate_lap"]),
        a_notch=p["notch_area"], notch_length=p["notch_length"],
        edge=SMOOTHING.port_edge_rad, b_line=b_line, v_side=q["v_side"],
        p_omega=q["omega_p"], p_vd=p["pump_dead_volume"], p_area=q["a_p"],
        p_r=p["pump_pitch_radius"], p_tan=q["tan_amax"], p_idx=p["pump_plate_index"],
        p_gl=gl("pump"),
        m_omega=omega_m, m_vd=p["motor_dead_volume"], m_area=q["a_m"],
        m_r=p["motor_pitch_radius"], m_tan=q["tan_b"], m_idx=p["motor_plate_index"],
        m_gl=gl("motor"))
    n = len(dp)
    return np.ascontiguousarray(np.column_stack(
        [np.broadcast_to(np.asarray(cols[f], float), (n,)) for f in R.RIPPLE_FIELDS]))


def torque_ripple(p, q, coef) -> np.ndarray:
    """Torque ripple [%] at steady full stroke and the load pressure (``ripple``)."""
    P = ripple_inputs(p, q)
    out = np.empty(P.shape[0])
    R.ripple_kernel(P, coef["k_line"], coef["k_motor"], R.N_STEPS, R.N_PHASE,
                    SMOOTHING.vacuum_floor_pa, Z, out)
    return 100.0 * out


Z95 = 1.959963984540054
"""Half-width of a two-sided 95 % normal interval, in standard errors."""


def coefficient_stderr(jac: np.ndarray, residuals: np.ndarray) -> np.ndarray:
    """Standard errors of least-squares coefficients from the Jacobian at the solution:
    cov = s^2 (J^T J)^-1 with s^2 = |r|^2 / (m - n) (Gauss-Newton; a pseudo-inverse for
    a coefficient the data do not determine, which then gets an infinite error).

    >>> J = np.array([[1.0], [1.0], [1.0], [1.0]])
    >>> round(float(coefficient_stderr(J, np.array([1.0, -1.0, 1.0, -1.0]))[0]), 4)
    0.5774
    """
    m, n = jac.shape
    s2 = float(residuals @ residuals) / max(m - n, 1)
    jtj = jac.T @ jac
    out = np.full(n, np.inf)
    if not np.all(np.isfinite(jtj)):
        return out
    u, sv, _ = np.linalg.svd(jtj)
    ok = sv > sv.max() * 1e-12 if sv.size and sv.max() > 0 else np.zeros(n, bool)
    if ok.all():
        out = np.sqrt(np.clip(np.diag(np.linalg.inv(jtj)) * s2, 0.0, None))
    return out


class MeanValueROM(Surrogate):
    """Mean-value reduced model with a handful of fitted physical coefficients.

    Parameters
    ----------
    fit_coefficients : fit the coefficients of ``COEFFICIENTS`` with least squares
        (False keeps the physical defaults).
    coefficients : starting (or, unfitted, final) values; defaults from COEFFICIENTS.
    """

    name = "rom"
    supports_std = False

    def __init__(self, fit_coefficients: bool = True, coefficients: dict | None = None):
        self.fit_coefficients = fit_coefficients
        self.coefficients = coefficients

    def _coef0(self) -> dict:
        c = default_coefficients()
        c.update(self.coefficients or {})
        unknown = set(c) - set(COEFFICIENTS)
        if unknown:
            raise ValueError(f"unknown ROM coefficients {sorted(unknown)}; known: "
                             f"{sorted(COEFFICIENTS)}")
        return c

    def _fit(self, X, Y):
        self.base_ = Params.nominal().to_dict()
        self.base_.update(dict(self.space_.fixed))
        coef = self._coef0()
        self.fit_report_ = {}
        if self.fit_coefficients:
            p = design_params(self.space_.names, X, self.space_.derived, self.base_)
            q = derived_quantities(p)
            for group, (names, targets) in GROUPS.items():
                cols = [CTQS.index(t) for t in targets]
                scale = np.maximum(Y[:, cols].std(axis=0), 1e-6 * np.abs(Y[:, cols]).mean(axis=0))

                def resid(theta, names=names, cols=cols, scale=scale, group=group):
                    c = dict(coef)
                    c.update(zip(names, theta))
                    pred = self._group(group, p, q, c)
                    return ((pred - Y[:, cols]) / scale).ravel()

                x0 = np.array([coef[k] for k in names])
                lo = np.array([COEFFICIENTS[k][1] for k in names])
                hi = np.array([COEFFICIENTS[k][2] for k in names])
                r0 = resid(x0)
                # the stall/creep switch makes the cost non-smooth: start least_squares
                # from the best of a small grid around the physical defaults
                grid = [np.clip(x0 * np.array(f), lo, hi)
                        for f in itertools.product((0.5, 1.0, 2.0), repeat=len(names))]
                start = min(grid, key=lambda th: float(np.sum(resid(th) ** 2)))
                sol = least_squares(resid, start, bounds=(lo, hi), diff_step=1e-3, x_scale=1.0)
                coef.update(zip(names, (float(v) for v in sol.x)))
                se = coefficient_stderr(sol.jac, sol.fun)
                at_bound = [k for k, a in zip(names, sol.active_mask) if a != 0]
                for k in at_bound:
                    warnings.warn(f"ROM coefficient {k} ({group}) = {coef[k]:.4g} ended at its "
                                  f"bound [{COEFFICIENTS[k][1]:g}, {COEFFICIENTS[k][2]:g}]: "
                                  "the data want a value the physics range excludes",
                                  RuntimeWarning, stacklevel=2)
                self.fit_report_[group] = {
                    "coefficients": {k: coef[k] for k in names},
                    "stderr": {k: float(e) for k, e in zip(names, se)},
                    "ci95": {k: [coef[k] - Z95 * float(e), coef[k] + Z95 * float(e)]
                             for k, e in zip(names, se)},
                    "at_bound": at_bound,
                    "rms_scaled_residual_unfitted": float(np.sqrt(np.mean(r0 ** 2))),
                    "rms_scaled_residual_fitted": float(np.sqrt(np.mean(sol.fun ** 2))),
                    "nfev": int(sol.nfev)}
        self.coef_ = coef

    @staticmethod
    def _group(group, p, q, coef) -> np.ndarray:
        if group == "neutral":
            fn = neutral_balance(p, q, +1, coef)["dp"] / PSI
            rn = neutral_balance(p, q, -1, coef)["dp"] / PSI
            return np.column_stack([fn, rn])
        if group == "start":
            return starting_torque(p, q, coef)[:, None]
        return torque_ripple(p, q, coef)[:, None]

    def _predict(self, X, return_std):
        p = design_params(self.space_.names, X, self.space_.derived, self.base_)
        q = derived_quantities(p)
        out = np.column_stack([self._group(g, p, q, self.coef_) for g in GROUPS])
        order = [t for g in GROUPS.values() for t in g[1]]
        return out[:, [order.index(c) for c in CTQS]], None

    def _save_state(self, path):
        return {"coefficients": self.coef_, "base": self.base_, "fit_report": getattr(self, "fit_report_", {}),
                "coefficient_meaning": {k: v[3] for k, v in COEFFICIENTS.items()}}

    def _load_state(self, state, path):
        self.coef_ = {k: float(v) for k, v in state["coefficients"].items()}
        self.base_ = {k: float(v) for k, v in state["base"].items()}
        self.fit_report_ = state.get("fit_report", {})
