"""The closed-loop circuit: the assembled equations, the one compiled kernel (``evaluate``).

The state, input and aux layout is ``layout`` (paper section 2.4: "each component either
supplies or extracts fluid from both hydraulic lines"), the packed parameters ``pack``
(``P[K.<NAME>]``). Components (one module each)
return the flows and forces they add to the nodes they touch; ``evaluate`` sums them
into the time derivative of every state and, for the implicit integrator, into the
Jacobian in the block form the integrator exploits:

* 18 chamber pressures (9 pump, 9 motor): each couples only to its own pressure
  (diagonal ``dg``), to the two sides, its unit's shaft angle and the swash (pump) or
  motor speed (motor): ``bk[k, :5]`` in the columns ``PUMP_COLS`` / ``MOTOR_COLS``;
* 12 other states with a dense Jacobian ``e``, into whose rows ``PUMP_ROWS`` /
  ``MOTOR_ROWS`` each chamber feeds back through ``ck[k, :3]``.

Sides (MODEL.md section 1): side 1 joins pump port B to motor port A, side 2 joins pump
port A to motor port B. Pressures are absolute, SI throughout.
"""

import numpy as np
from numba import njit

from ._jit import JIT

from . import fluid
from .charge import charge_pump_flow
from .check_valve import check_valve_flow
from .flushing import flushing_flow
from .friction import bristle_friction
from .layout import (A_COMP, A_MSWASH, A_QCP, A_QCR, A_QCTRL, A_QCV1, A_QCV2, A_QDRAIN, A_QF1,
                     A_QF2, A_QLEAK, A_QMOTOR, A_QPUMP, A_QR1, A_QR2, A_SPOOL, A_TFRIC, A_TLOAD,
                     A_TORQUE, A_VRATE, MOTOR_COLS, MOTOR_ROWS, N_AUX, N_CH, N_OTHER, N_STATE,
                     P1, P2, PC, PM0, PP0, PS1, PS2, PUMP_COLS, PUMP_ROWS, THM, THP, U_DYNO_GAIN,
                     U_IFWD, U_IREV, U_TLOAD, U_WP, V, WM, WR, X, Z, ZM)
from .lines import pressure_rate
from .orifice import orifice_flow
from .pack import K
from .relief import relief_flow
from .rotating_group import (chamber_loop, motor_group, pump_group, shaft_arm, shaft_jacobian,
                             swash_arm, swash_jacobian)
from .swash_control import (centring_spring_force, end_stop_force, spool_command,
                            valve_openings)

DYNO_WASHOUT_S = 0.1
"""Time constant [s] with which the dynamometer's reference follows the motor speed.

The test-bench load is T_load = T(t) + G(t) (omega_m - omega_ref), d omega_ref/dt =
(omega_m - omega_ref) / DYNO_WASHOUT_S: the gain G damps the line/flywheel resonance
while, once settled, the load is exactly T(t) and the loop runs at the pressure it sets."""


@njit(**JIT)
def workspace():
    """The arrays ``evaluate`` writes, allocated once per run: (f, dg, bk, ck, e, aux), the
    right-hand side, the chambers' diagonal and their couplings (``bk`` to the five other
    states a chamber sees, ``ck`` the three rows that see it), the other states' dense
    block and the auxiliary signals.

    Returns
    -------
    tuple of numpy.ndarray
        (f, dg, bk, ck, e, aux): shapes (N_STATE,), (N_CH,), (N_CH, 5), (N_CH, 3),
        (N_OTHER, N_OTHER) and (N_AUX,), zeros.
    """
    return (np.zeros(N_STATE), np.zeros(N_CH), np.zeros((N_CH, 5)), np.zeros((N_CH, 3)),
            np.zeros((N_OTHER, N_OTHER)), np.zeros(N_AUX))


@njit(_nrt=False, **JIT)
def evaluate(y, u, P, f, dg, bk, ck, e, jac, aux):
    """Time derivative ``f`` of the state ``y`` under inputs ``u``; Jacobian blocks if ``jac``.

    y: state (layout above); u: inputs (U_*); P: packed parameters (``pack``).
    f: out, dy/dt. dg, bk, ck, e: out, Jacobian blocks (see module docstring).
    aux: out, auxiliary outputs (AUX_NAMES), always filled.

    The chamber loops are ``rotating_group.chamber_loop``, inlined here. ``evaluate``
    allocates nothing, so it is compiled without numba's reference counting
    (``_nrt=False``): numba could not prune the count updates of the arrays handed to
    the inlined loop, which made it slower than the two loops written out.

    Parameters
    ----------
    y : numpy.ndarray
        The state (``layout``), SI units.
    u : numpy.ndarray
        The inputs (U_*: currents [A], pump speed [rad/s], load torque [N m]).
    P : numpy.ndarray
        The packed parameters (``pack.pack``).
    f : numpy.ndarray
        Out: dy/dt.
    dg, bk, ck, e : numpy.ndarray
        Out: the Jacobian blocks (module docstring), written when ``jac``.
    jac : bool
        Whether to fill the Jacobian blocks.
    aux : numpy.ndarray
        Out: the auxiliary signals (AUX_NAMES).

    Returns
    -------
    None
        Everything goes to the output arrays.
    """
    pcase = P[K.CASE_PRESSURE]
    bl = P[K.BULK_MODULUS]
    eps = P[K.AIR_FRACTION]
    cq = P[K.ORIFICE_FLOW_COEFFICIENT]
    dpt = P[K.ORIFICE_TRANSITION_PRESSURE]
    pfl = P[K.SMOOTH_VACUUM_FLOOR_PA]
    oil = (pcase, bl, eps, pfl, cq, dpt)
    plate = (P[K.KIDNEY_AREA], P[K.PORT_HALF_WIDTH], P[K.KIDNEY_HALF_SPAN], P[K.NOTCH_AREA],
             P[K.NOTCH_LENGTH], P[K.SMOOTH_PORT_EDGE_RAD])
    p1 = y[P1]
    p2 = y[P2]
    pc = y[PC]
    ps1 = y[PS1]
    ps2 = y[PS2]
    x = y[X]
    v = y[V]
    wm = y[WM]
    wp = u[U_WP]
    if jac:
        e[:, :] = 0.0

    # ---------------- rotating groups (9 chambers each, ``rotating_group``) -----------
    # side sums: net flow into side 1 / side 2 and their partials, leakage, compression
    # flow and volume rate, summed over the pump's chambers, then the motor's.
    # Pump port A is side 2, port B side 1; motor port A is side 1, port B side 2.
    arm = P[K.SERVO_ARM]
    (net2, dn2_dp2), (net1, dn1_dp1), totals, (_, q_into_pump), (dn2_dthp, dn1_dthp), \
        (moment, dm_da, dm_dth) = chamber_loop(
            y, pump_group(P, x, v), oil, plate, y[THP], wp, p2, p1, (0.0, 0.0), (0.0, 0.0),
            (0.0, 0.0, 0.0), swash_arm, swash_jacobian, f, dg, bk, ck, jac)
    q_pump = -q_into_pump         # delivered into side 1 through kidney B
    motor = motor_group(P)
    (net1, dn1_dp1), (net2, dn2_dp2), (leak, comp, vrate), (q_motor, _), \
        (dn1_dthm, dn2_dthm), (torque, dt_dw, dt_dth) = chamber_loop(
            y, motor, oil, plate, y[THM], wm, p1, p2, (net1, dn1_dp1), (net2, dn2_dp2), totals,
            shaft_arm, shaft_jacobian, f, dg, bk, ck, jac)
    # slipper drag (eq 24-25), the same for every piston
    torque -= Z * motor.radius * P[K.SLIPPER_DRAG_PER_SPEED] * wm
    dt_dw -= Z * motor.radius * P[K.SLIPPER_DRAG_PER_SPEED]
    dn1_dp2 = 0.0
    dn2_dp1 = 0.0

    # ---------------- valves on the sides ---------------------------------------------
    wck = P[K.SMOOTH_CHECK_BAND]
    pcv = P[K.CHECK_CRACKING_PRESSURE]
    bcv = P[K.CHECK_OPEN_BAND]
    acv = P[K.CHECK_AREA]
    q_cv1, dcv1_dc, dcv1_d1 = check_valve_flow(pc, p1, pcv, bcv, acv, cq, dpt, wck)
    q_cv2, dcv2_dc, dcv2_d2 = check_valve_flow(pc, p2, pcv, bcv, acv, cq, dpt, wck)
    pip = P[K.IPOR_PRESSURE]
    gip = P[K.IPOR_GRADIENT]
    wrl = P[K.SMOOTH_RELIEF_PA]
    q_r1, dr1 = relief_flow(p1 - pcase, pip, gip, wrl)
    q_r2, dr2 = relief_flow(p2 - pcase, pip, gip, wrl)
    # flushing: side 2 drains when p1 - p2 exceeds the shift, side 1 when p2 - p1 does
    wsh = P[K.SMOOTH_SHUTTLE_BAND]
    psh = P[K.SHUTTLE_SHIFT_PRESSURE]
    bsh = P[K.SHUTTLE_BAND]
    af = P[K.FLUSHING_AREA]
    q_f2, df2_dh, df2_dl = flushing_flow(p1, p2, pcase, psh, bsh, af, cq, dpt, wsh)
    q_f1, df1_dh, df1_dl = flushing_flow(p2, p1, pcase, psh, bsh, af, cq, dpt, wsh)
    net1 += q_cv1 - q_r1 + q_r2 - q_f1
    net2 += q_cv2 + q_r1 - q_r2 - q_f2
    vl = P[K.LINE_VOLUME]
    b1, db1 = fluid.bulk_modulus(p1, bl, eps, pfl)
    b2, db2 = fluid.bulk_modulus(p2, bl, eps, pfl)
    f[P1] = b1 / vl * net1
    f[P2] = b2 / vl * net2
    comp += net1 + net2

    # ---------------- charge circuit and swash control ---------------------------------
    q_cp = charge_pump_flow(P[K.CHARGE_DISPLACEMENT], wp)
    q_cr, dcr = relief_flow(pc - pcase, P[K.CHARGE_RELIEF_PRESSURE], P[K.CHARGE_RELIEF_GRADIENT],
                            wrl)
    wsp = P[K.SMOOTH_SPOOL]
    y_sp = spool_command(u[U_IFWD], u[U_IREV], P[K.SOLENOID_THRESHOLD_CURRENT],
                         P[K.SOLENOID_FULL_CURRENT], wsp)
    a_s1, a_d1, a_s2, a_d2 = valve_openings(y_sp, P[K.CONTROL_ORIFICE_AREA], wsp)
    q_s1, g_s1, _ = orifice_flow(a_s1, pc - ps1, cq, dpt)
    q_d1, g_d1, _ = orifice_flow(a_d1, ps1 - pcase, cq, dpt)
    q_s2, g_s2, _ = orifice_flow(a_s2, pc - ps2, cq, dpt)
    q_d2, g_d2, _ = orifice_flow(a_d2, ps2 - pcase, cq, dpt)
    netc = q_cp - q_cr - q_cv1 - q_cv2 - q_s1 - q_s2
    bc, dbc = fluid.bulk_modulus(pc, bl, eps, pfl)
    f[PC] = bc / P[K.CHARGE_VOLUME] * netc
    comp += netc
    a_s = P[K.SERVO_AREA]
    vs0 = P[K.SERVO_DEAD_VOLUME]
    xmax = P[K.SERVO_MAX_STROKE]
    vs1 = vs0 + a_s * (xmax + x)   # chamber 1 is smallest at x = -x_max
    vs2 = vs0 + a_s * (xmax - x)
    nets1 = q_s1 - q_d1 - a_s * v
    nets2 = q_s2 - q_d2 + a_s * v
    bs1, dbs1 = fluid.bulk_modulus(ps1, bl, eps, pfl)
    bs2, dbs2 = fluid.bulk_modulus(ps2, bl, eps, pfl)
    f[PS1] = bs1 / vs1 * nets1
    f[PS2] = bs2 / vs2 * nets2
    comp += nets1 + nets2

    msrv = P[K.SERVO_MASS]
    f_spring, dfs_dx = centring_spring_force(x, P[K.SERVO_SPRING_RATE], P[K.SERVO_NULL_OFFSET])
    f_stop, dst_dx, dst_dv = end_stop_force(x, v, xmax, P[K.END_STOP_STIFFNESS],
                                            P[K.END_STOP_DAMPING], P[K.SMOOTH_END_STOP_M])
    # eq 19: M x'' = A_s (p_s1 - p_s2) - K (x - x_null) - c x' + M_x / arm (+ end stops)
    force = a_s * (ps1 - ps2) + f_spring - P[K.SERVO_DAMPING] * v + moment / arm + f_stop
    f[X] = v
    f[V] = force / msrv

    zr_m, dzm_dw, dzm_dz, t_fr, dtf_dw, dtf_dz = bristle_friction(
        wm, y[ZM], P[K.MOTOR_COULOMB_TORQUE], P[K.MOTOR_BREAKAWAY_TORQUE],
        P[K.MOTOR_STRIBECK_SPEED], P[K.MOTOR_BRISTLE_STIFFNESS], P[K.MOTOR_BRISTLE_DAMPING],
        P[K.MOTOR_VISCOUS_FRICTION], P[K.SMOOTH_MOTOR_SPEED_RAD_S], P[K.SMOOTH_BRISTLE_ONSET])
    jm = P[K.MOTOR_INERTIA]
    t_load = u[U_TLOAD] + u[U_DYNO_GAIN] * (wm - y[WR])
    f[WM] = (torque - t_fr - t_load) / jm
    f[WR] = (wm - y[WR]) / DYNO_WASHOUT_S
    f[ZM] = zr_m
    f[THM] = wm
    f[THP] = wp

    aux[A_QPUMP] = q_pump
    aux[A_QMOTOR] = q_motor
    aux[A_TORQUE] = torque
    aux[A_TFRIC] = t_fr
    aux[A_MSWASH] = moment
    aux[A_QCV1] = q_cv1
    aux[A_QCV2] = q_cv2
    aux[A_QR1] = q_r1
    aux[A_QR2] = q_r2
    aux[A_QCR] = q_cr
    aux[A_QF1] = q_f1
    aux[A_QF2] = q_f2
    aux[A_QLEAK] = leak
    aux[A_QCTRL] = q_s1 + q_s2
    aux[A_QDRAIN] = q_d1 + q_d2
    aux[A_QCP] = q_cp
    aux[A_COMP] = comp
    aux[A_VRATE] = vrate
    aux[A_SPOOL] = y_sp
    aux[A_TLOAD] = t_load

    if not jac:
        return
    # ---------------- Jacobian of the "other" block ------------------------------------
    o1 = P1 - N_CH
    o2 = P2 - N_CH
    oc = PC - N_CH
    os1 = PS1 - N_CH
    os2 = PS2 - N_CH
    ox = X - N_CH
    ov = V - N_CH
    ow = WM - N_CH
    ozm = ZM - N_CH
    otm = THM - N_CH
    otp = THP - N_CH
    # side 1: net1 = sum(chambers) + q_cv1 - q_r1 + q_r2 - q_f1
    dn1_dp1 += dcv1_d1 - dr1 - df1_dl
    dn1_dp2 += dr2 - df1_dh
    dn2_dp2 += dcv2_d2 - dr2 - df2_dl
    dn2_dp1 += dr1 - df2_dh
    _, e[o1, o1] = pressure_rate(b1, db1, vl, net1, dn1_dp1)
    e[o1, o2] = b1 / vl * dn1_dp2
    e[o1, oc] = b1 / vl * dcv1_dc
    e[o1, otp] = b1 / vl * dn1_dthp
    e[o1, otm] = b1 / vl * dn1_dthm
    _, e[o2, o2] = pressure_rate(b2, db2, vl, net2, dn2_dp2)
    e[o2, o1] = b2 / vl * dn2_dp1
    e[o2, oc] = b2 / vl * dcv2_dc
    e[o2, otp] = b2 / vl * dn2_dthp
    e[o2, otm] = b2 / vl * dn2_dthm
    # charge node
    vc = P[K.CHARGE_VOLUME]
    _, e[oc, oc] = pressure_rate(bc, dbc, vc, netc, -dcr - dcv1_dc - dcv2_dc - g_s1 - g_s2)
    e[oc, o1] = -bc / vc * dcv1_d1
    e[oc, o2] = -bc / vc * dcv2_d2
    e[oc, os1] = bc / vc * g_s1
    e[oc, os2] = bc / vc * g_s2
    # servo chambers
    _, e[os1, os1] = pressure_rate(bs1, dbs1, vs1, nets1, -g_s1 - g_d1)
    e[os1, oc] = bs1 / vs1 * g_s1
    e[os1, ox] = -bs1 * nets1 / (vs1 * vs1) * a_s
    e[os1, ov] = -bs1 / vs1 * a_s
    _, e[os2, os2] = pressure_rate(bs2, dbs2, vs2, nets2, -g_s2 - g_d2)
    e[os2, oc] = bs2 / vs2 * g_s2
    e[os2, ox] = bs2 * nets2 / (vs2 * vs2) * a_s
    e[os2, ov] = bs2 / vs2 * a_s
    # servo piston
    e[ox, ov] = 1.0
    e[ov, os1] = a_s / msrv
    e[ov, os2] = -a_s / msrv
    e[ov, ox] = (dfs_dx + dst_dx + dm_da / (arm * arm)) / msrv
    e[ov, ov] = (-P[K.SERVO_DAMPING] + dst_dv) / msrv
    e[ov, otp] = dm_dth / arm / msrv
    # motor shaft
    owr = WR - N_CH
    e[ow, ow] = (dt_dw - dtf_dw - u[U_DYNO_GAIN]) / jm
    e[ow, owr] = u[U_DYNO_GAIN] / jm
    e[owr, ow] = 1.0 / DYNO_WASHOUT_S
    e[owr, owr] = -1.0 / DYNO_WASHOUT_S
    e[ow, ozm] = -dtf_dz / jm
    e[ow, otm] = dt_dth / jm
    e[ozm, ow] = dzm_dw
    e[ozm, ozm] = dzm_dz
    e[otm, ow] = 1.0
    # scale the chamber -> other couplings into derivatives of f
    for k in range(N_CH):
        ck[k, 0] *= b1 / vl
        ck[k, 1] *= b2 / vl
    for k in range(PP0, PP0 + Z):
        ck[k, 2] *= 1.0 / (arm * msrv)
    for k in range(PM0, PM0 + Z):
        ck[k, 2] *= 1.0 / jm


def rhs(y, u, P):
    """dy/dt as a new array (Python convenience around ``evaluate``).

    Parameters
    ----------
    y : array_like
        The state.
    u : array_like
        The inputs.
    P : numpy.ndarray
        The packed parameters.

    Returns
    -------
    numpy.ndarray
        dy/dt, shape (N_STATE,).
    """
    f = np.zeros(N_STATE)
    _scratch_eval(y, u, P, f, False)
    return f


def dense_jacobian(y, u, P):
    """The full N_STATE x N_STATE Jacobian assembled from the blocks of ``evaluate``.

    Parameters
    ----------
    y : array_like
        The state.
    u : array_like
        The inputs.
    P : numpy.ndarray
        The packed parameters.

    Returns
    -------
    numpy.ndarray
        d(dy/dt)/dy, shape (N_STATE, N_STATE).
    """
    f = np.zeros(N_STATE)
    dg, bk, ck, e = _scratch_eval(y, u, P, f, True)
    jm = np.zeros((N_STATE, N_STATE))
    jm[N_CH:, N_CH:] = e
    for k in range(N_CH):
        jm[k, k] = dg[k]
        cols = PUMP_COLS if k < PM0 else MOTOR_COLS
        rows = PUMP_ROWS if k < PM0 else MOTOR_ROWS
        for c in range(5):
            jm[k, N_CH + cols[c]] += bk[k, c] if not (k >= PM0 and c == 4) else 0.0
        for r in range(3):
            jm[N_CH + rows[r], k] += ck[k, r]
    return jm


def _scratch_eval(y, u, P, f, jac):
    dg = np.zeros(N_CH)
    bk = np.zeros((N_CH, 5))
    ck = np.zeros((N_CH, 3))
    e = np.zeros((N_OTHER, N_OTHER))
    aux = np.zeros(N_AUX)
    evaluate(np.asarray(y, float), np.asarray(u, float), P, f, dg, bk, ck, e, jac, aux)
    return dg, bk, ck, e
