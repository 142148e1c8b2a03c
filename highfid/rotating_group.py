"""The nine chambers of a rotating group, one loop for the pump and the motor (MODEL.md
section 2, items 1, 2 and 4).

Both units are nine pistons on a swash plate running over a valve plate: per chamber the
pressure rate from mass conservation (paper 2.1.1, MODEL.md 2 item 1)

    dp_i/dt = B(p_i) / V_i * (Q_A,i + Q_B,i - Q_leak,i - dV_i/dt)

with the kidney flows through the valve-plate area (eq 1-5, orifice law eq 3), the laminar
bore leakage (MODEL.md 2.1) and the volume and its rate (eq 7-8, ``piston``). The units
differ only in what is fixed and in what the pistons' axial force acts on:

* pump: the swash angle is a state (servo position x = arm * alpha), the shaft speed an
  input; the forces give the moment on the swash about its pivot (eq 10-15,
  ``swash_arm`` / ``swash_jacobian``);
* motor: the swash angle is fixed (beta, no pivot offset), the shaft speed is a state;
  the forces give the torque on the shaft (eq 22-31, ``shaft_arm`` / ``shaft_jacobian``).

``chamber_loop`` takes the unit as a ``Group`` (its geometry and state) and those two
functions; numba inlines it into ``circuit.evaluate`` (``inline="always"``), once per
unit, so each copy calls its unit's functions directly. Inlined, the loop compiles to
the code the two written-out loops gave (the same results, bit for bit), and the
functions passed in never become run-time values, which numba could not cache.
Signs and sides as in ``circuit`` (MODEL.md section 1): side 1 joins pump port B to motor
port A, side 2 joins pump port A to motor port B.
"""
import math
from collections import namedtuple

import numpy as np
from numba import njit

from ._jit import JIT

from . import fluid
from .layout import PM0, PP0, Z
from .motor import piston_torque_arm
from .orifice import orifice_flow
from .pack import K
from .piston import chamber_volume, chamber_volume_rate
from .pump import piston_axial_force, swash_moment_arm
from .valve_plate import kidney_area, wrap_pi

_SIN_I = np.sin(2.0 * np.pi * np.arange(Z) / Z)   # piston i sits at theta + 2 pi i / z
_COS_I = np.cos(2.0 * np.pi * np.arange(Z) / Z)

Group = namedtuple("Group", ("first", "area", "radius", "offset", "tan", "tan_max", "sec2",
                             "angle_rate", "dead_volume", "leak", "mass", "plate_index",
                             "side_a", "arm"))
Group.__doc__ = """One rotating group as ``chamber_loop`` reads it.

first: state index of its first chamber; area: piston area A_p [m^2]; radius: pitch
radius R [m]; offset: swash pivot offset e [m]; tan, sec2: tan and sec^2 of the swash
angle; tan_max: tan of the largest swash angle (the stroke that sets the volume floor,
eq 7); angle_rate: d alpha/dt [rad/s]; dead_volume [m^3]; leak: bore leakage conductance
[m^3/(s Pa)]; mass: piston mass [kg]; plate_index: valve-plate indexing angle [rad];
side_a: the side kidney A opens to, 0 for side 1 (the motor's port A), 1 for side 2 (the
pump's); arm: servo linkage arm [m] (x = arm * alpha, the pump's; the motor's swash has
none).
"""


@njit(**JIT)
def pump_group(P, x, v):
    """The pump's ``Group`` at servo position ``x`` [m] and velocity ``v`` [m/s]:
    alpha = x / arm (eq 19).

    Parameters
    ----------
    P : numpy.ndarray
        The packed parameters.
    x : float
        Servo piston position [m].
    v : float
        Servo piston velocity [m/s].

    Returns
    -------
    Group
        The pump's rotating group.
    """
    arm = P[K.SERVO_ARM]
    tan_a = math.tan(x / arm)
    return Group(PP0, P[K.PUMP_PISTON_AREA], P[K.PUMP_PITCH_RADIUS], P[K.PUMP_PIVOT_OFFSET],
                 tan_a, P[K.PUMP_TAN_MAX_SWASH], 1.0 + tan_a * tan_a, v / arm,
                 P[K.PUMP_DEAD_VOLUME], P[K.PUMP_BORE_CONDUCTANCE], P[K.PUMP_PISTON_MASS],
                 P[K.PUMP_PLATE_INDEX], 1, arm)


@njit(**JIT)
def motor_group(P):
    """The motor's ``Group``: fixed swash angle beta, no pivot offset (2.2, eq 30-31).

    Parameters
    ----------
    P : numpy.ndarray
        The packed parameters.

    Returns
    -------
    Group
        The motor's rotating group.
    """
    tb = P[K.MOTOR_TAN_SWASH]
    return Group(PM0, P[K.MOTOR_PISTON_AREA], P[K.MOTOR_PITCH_RADIUS], 0.0, tb, tb,
                 1.0 + tb * tb, 0.0, P[K.MOTOR_DEAD_VOLUME], P[K.MOTOR_BORE_CONDUCTANCE],
                 P[K.MOTOR_PISTON_MASS], P[K.MOTOR_PLATE_INDEX], 0, 1.0)


@njit(**JIT)
def port_flow(area, d_area, dp, cq, dp_t):
    """Orifice flow through a valve-plate port; a closed port (no area, no slope) costs
    nothing (most chambers face only one kidney at a time).

    Parameters
    ----------
    area : float
        Port flow area [m^2].
    d_area : float
        Its derivative by the shaft angle [m^2/rad].
    dp : float
        Pressure drop [Pa].
    cq : float
        Cd sqrt(2 / rho) [m^1.5 kg^-0.5].
    dp_t : float
        Laminar transition pressure [Pa].

    Returns
    -------
    q, dq_ddp, k : float
        As ``orifice.orifice_flow``; zeros for a closed port.
    """
    if area == 0.0 and d_area == 0.0:
        return 0.0, 0.0, 0.0
    return orifice_flow(area, dp, cq, dp_t)


@njit(**JIT)
def swash_arm(g, sin_t, cos_t):
    """Arm [m] of a pump piston's axial force about the swash pivot (eq 14).

    Parameters
    ----------
    g : Group
        The pump's group.
    sin_t, cos_t : float
        sin and cos of the piston's angle [-].

    Returns
    -------
    float
        The arm [m].
    """
    return swash_moment_arm(g.radius, g.offset, sin_t, g.sec2)


@njit(**JIT)
def swash_jacobian(g, omega, sin_t, cos_t, fz, dfz_dtan, marm, bv, net, vol):
    """A pump chamber's Jacobian terms that depend on what moves its pistons.

    Returns d(dV/dt)/dtheta; the chamber row's entries in the servo position and
    velocity columns (alpha = x / arm); and this piston's parts of dM/dalpha and
    dM/dtheta of the swash moment M (eq 14-15; ``fz``, ``dfz_dtan`` from
    ``pump.piston_axial_force``, ``marm`` from ``swash_arm``).

    Parameters
    ----------
    g : Group
        The pump's group.
    omega : float
        Shaft speed [rad/s].
    sin_t, cos_t : float
        sin and cos of the piston's angle [-].
    fz, dfz_dtan : float
        The piston's axial force [N] and its derivative by tan(alpha) [N].
    marm : float
        Its moment arm [m].
    bv : float
        Bulk modulus over chamber volume [Pa/m^3].
    net : float
        Net flow into the chamber [m^3/s].
    vol : float
        Chamber volume [m^3].

    Returns
    -------
    tuple of float
        (d(dV/dt)/dtheta, d(dp/dt)/dx, d(dp/dt)/dv, dM/dalpha, dM/dtheta).
    """
    a_p, rr, ee, tan_a, sec2, adot = g.area, g.radius, g.offset, g.tan, g.sec2, g.angle_rate
    ddv_dth = a_p * (rr * cos_t * sec2 * adot - rr * sin_t * tan_a * omega)
    dv_da = a_p * (rr * sin_t - ee) * sec2
    ddv_da = a_p * ((rr * sin_t - ee) * 2.0 * sec2 * tan_a * adot + rr * cos_t * sec2 * omega)
    d_x = (-bv * ddv_da - bv * net / vol * dv_da) / g.arm
    d_v = -bv * a_p * (rr * sin_t - ee) * sec2 / g.arm
    dm_da = dfz_dtan * sec2 * marm + fz * (rr * sin_t - ee) * 2.0 * sec2 * tan_a
    dm_dth = g.mass * rr * tan_a * omega * omega * cos_t * marm + fz * rr * cos_t * sec2
    return ddv_dth, d_x, d_v, dm_da, dm_dth


@njit(**JIT)
def shaft_arm(g, sin_t, cos_t):
    """Arm [m] of a motor piston's axial force about the shaft: R tan(beta) cos(phi)
    (eq 22, 30).

    Parameters
    ----------
    g : Group
        The motor's group.
    sin_t, cos_t : float
        sin and cos of the piston's angle [-].

    Returns
    -------
    float
        The arm [m].
    """
    return piston_torque_arm(g.radius, g.tan, cos_t)


@njit(**JIT)
def shaft_jacobian(g, omega, sin_t, cos_t, fz, dfz_dtan, tarm, bv, net, vol):
    """A motor chamber's Jacobian terms that depend on what moves its pistons.

    Returns d(dV/dt)/dtheta; the chamber row's entry in the motor speed column (and 0 for
    the unused fifth column); and this piston's parts of dT/domega and dT/dtheta of the
    shaft torque T (eq 30-31; ``fz`` from ``pump.piston_axial_force``, ``tarm`` from
    ``shaft_arm``).

    Parameters
    ----------
    g : Group
        The motor's group.
    omega : float
        Shaft speed [rad/s].
    sin_t, cos_t : float
        sin and cos of the piston's angle [-].
    fz, dfz_dtan : float
        The piston's axial force [N] and its derivative by tan(beta) [N].
    tarm : float
        Its torque arm [m].
    bv : float
        Bulk modulus over chamber volume [Pa/m^3].
    net : float
        Net flow into the chamber [m^3/s].
    vol : float
        Chamber volume [m^3].

    Returns
    -------
    tuple of float
        (d(dV/dt)/dtheta, d(dp/dt)/domega, 0, dT/domega, dT/dtheta).
    """
    a_m, rm, tb = g.area, g.radius, g.tan
    ddv_dth = -a_m * rm * sin_t * tb * omega
    d_w = -bv * a_m * rm * cos_t * tb
    dt_dw = 2.0 * g.mass * rm * tb * omega * sin_t * tarm
    dt_dth = g.mass * rm * tb * omega * omega * cos_t * tarm - fz * rm * tb * sin_t
    return ddv_dth, d_w, 0.0, dt_dw, dt_dth


@njit(inline="always", **JIT)
def chamber_loop(y, g, oil, plate, theta, omega, p_a, p_b, sums_a, sums_b, totals, arm_of,
                 jacobian_of, f, dg, bk, ck, jac):
    """The nine chambers of rotating group ``g``: their pressure rates into ``f`` and, if
    ``jac``, their Jacobian blocks ``dg``, ``bk``, ``ck`` (``circuit`` module docstring).

    oil = (case pressure, liquid bulk modulus, air fraction, vacuum floor [Pa], orifice
    flow coefficient, laminar transition pressure); plate = (kidney area, port
    half-width, kidney half-span, notch area, notch length, edge smoothing) of
    ``valve_plate.kidney_area``, the same plate on both units (both read from the packed
    parameters once, in ``circuit.evaluate``);
    theta, omega: the unit's shaft angle [rad] and speed [rad/s]; p_a, p_b: pressures
    [Pa] of the sides its kidneys A and B open to (``Group.side_a``); arm_of,
    jacobian_of: the unit's ``swash_arm``, ``swash_jacobian`` (pump) or ``shaft_arm``,
    ``shaft_jacobian`` (motor). ``sums_a`` = (net flow into the side of kidney A, its
    derivative by that side's pressure), ``sums_b`` the same for kidney B and ``totals``
    = (leakage, compression flow, volume rate) are running sums over the units: they are
    returned with this unit's chambers added, chamber by chamber.

    Returns (sums_a, sums_b, totals, (flows into the chambers from kidney A, from B),
    (d net_a / d theta, d net_b / d theta), (the summed moment or torque of the pistons'
    axial forces, its derivative by the unit's other kinematic variable, alpha for the
    pump or omega for the motor, and by theta)).

    Parameters
    ----------
    y : numpy.ndarray
        The state.
    g : Group
        The rotating group.
    oil, plate : tuple of float
        The oil's and the valve plate's parameters (above).
    theta, omega : float
        Shaft angle [rad] and speed [rad/s].
    p_a, p_b : float
        Pressures of the sides of kidneys A and B [Pa].
    sums_a, sums_b, totals : tuple of float
        The running sums (above).
    arm_of, jacobian_of : callable
        The unit's arm and Jacobian terms.
    f, dg, bk, ck : numpy.ndarray
        Out: the rates and the Jacobian blocks.
    jac : bool
        Whether to fill the Jacobian blocks.

    Returns
    -------
    tuple
        (sums_a, sums_b, totals, the flows in from kidneys A and B, their derivatives by
        theta, the pistons' summed moment or torque and its derivatives), as above.
    """
    pcase, bl, eps, pfl, cq, dpt = oil
    ak, cc, hh, an, phn, ww = plate
    net_a, dna_dp = sums_a
    net_b, dnb_dp = sums_b
    leak, comp, vrate = totals
    col_a = g.side_a          # the Jacobian columns of the two sides (P1, P2 first)
    col_b = 1 - g.side_a
    two_pi_z = 2.0 * math.pi / Z
    s0 = math.sin(theta)
    c0 = math.cos(theta)
    q_in_a = 0.0
    q_in_b = 0.0
    dna_dth = 0.0
    dnb_dth = 0.0
    load = 0.0
    dl_dq = 0.0
    dl_dth = 0.0
    for i in range(Z):
        k = g.first + i
        si = _SIN_I[i]
        ci = _COS_I[i]
        sin_t = s0 * ci + c0 * si
        cos_t = c0 * ci - s0 * si
        th_i = theta + two_pi_z * i
        psi_a = wrap_pi(th_i - g.plate_index)
        psi_b = wrap_pi(th_i - math.pi - g.plate_index)
        a_a, da_a = kidney_area(psi_a, ak, cc, hh, an, phn, ww)
        a_b, da_b = kidney_area(psi_b, ak, cc, hh, an, phn, ww)
        p = y[k]
        # flows are into the chamber
        q_a, g_a, k_a = port_flow(a_a, da_a, p_a - p, cq, dpt)
        q_b, g_b, k_b = port_flow(a_b, da_b, p_b - p, cq, dpt)
        q_l = g.leak * (p - pcase)
        vol = chamber_volume(g.dead_volume, g.area, g.radius, g.offset, g.tan, g.tan_max,
                             sin_t)
        dvol = chamber_volume_rate(g.area, g.radius, g.offset, g.tan, g.sec2, g.angle_rate,
                                   sin_t, cos_t, omega)
        net = q_a + q_b - q_l - dvol
        b, db = fluid.bulk_modulus(p, bl, eps, pfl)
        f[k] = b / vol * net
        net_a -= q_a
        net_b -= q_b
        q_in_a += q_a
        q_in_b += q_b
        leak += q_l
        comp += net
        vrate += dvol
        fz, dfz_dtan = piston_axial_force(g.area, p - pcase, g.mass, g.radius, g.tan, sin_t,
                                          omega)
        arm = arm_of(g, sin_t, cos_t)
        load += fz * arm
        if jac:
            bv = b / vol
            dg[k] = (db * net + b * (-g_a - g_b - g.leak)) / vol
            dv_dth = g.area * g.radius * cos_t * g.tan
            ddv_dth, d_3, d_4, dl_dq_i, dl_dth_i = jacobian_of(
                g, omega, sin_t, cos_t, fz, dfz_dtan, arm, bv, net, vol)
            bk[k, col_a] = bv * g_a
            bk[k, col_b] = bv * g_b
            bk[k, 2] = bv * (k_a * da_a + k_b * da_b - ddv_dth) - bv * net / vol * dv_dth
            bk[k, 3] = d_3
            bk[k, 4] = d_4
            ck[k, col_a] = g_a
            ck[k, col_b] = g_b
            ck[k, 2] = g.area * arm
            dna_dp -= g_a
            dnb_dp -= g_b
            dna_dth -= k_a * da_a
            dnb_dth -= k_b * da_b
            dl_dq += dl_dq_i
            dl_dth += dl_dth_i
    return ((net_a, dna_dp), (net_b, dnb_dp), (leak, comp, vrate), (q_in_a, q_in_b),
            (dna_dth, dnb_dth), (load, dl_dq, dl_dth))
