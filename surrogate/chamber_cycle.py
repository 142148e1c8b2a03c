"""One chamber of a machine carried through a revolution between its two kidneys (paper
eq 1-3, 7-8), and what the ripple builds from it (``surrogate.ripple``): the machine's sum
over its pistons (``ring_sum``), a side's pressure under the flow (``pulsation``), and the
motor's speed at which it draws what the pump delivers (``motor_speed``).

Every piston of a machine sees the same pressure history, shifted by its pitch 2 pi / z,
so one chamber's revolution, with the simulator's own laws (``highfid.valve_plate``,
``highfid.orifice``, ``highfid.piston``, ``highfid.fluid``), stands for all of them.
"""
from __future__ import annotations

import math

from numba import njit

from highfid.fluid import bulk_modulus
from highfid.orifice import orifice_flow
from highfid.piston import chamber_volume, chamber_volume_rate
from highfid.valve_plate import kidney_area, wrap_pi


@njit(cache=True)
def chamber_cycle(n, omega, v_dead, area, r, tan_a, idx, p_a, p_b, p_case, g_leak, b_liquid,
                  eps0, p_floor, cq, dp_t, a_kidney, c, h, a_notch, phi_n, edge, out_p,
                  out_qa, out_qb):
    """One revolution of one chamber at full stroke between kidney A (pressure p_a) and
    kidney B (p_b), integrated by implicit Euler in the angle from the middle of kidney A.

    Fills, at theta_k = idx + 2 pi (k + 1) / n: the chamber pressure ``out_p`` [Pa] and
    the flows into the chamber from A and B [m^3/s] (``highfid.circuit`` conventions:
    kidney A centred at theta = idx, cos(theta) > 0). Pump and motor differ only in
    which kidney is high.

    Solves, per step, V / B dp/dt = Q_A + Q_B - Q_leak - dV/dt (paper eq 8) with
    ``highfid.orifice.orifice_flow`` (eq 3), ``highfid.valve_plate.kidney_area`` (eq 1-2),
    ``highfid.piston.chamber_volume`` / ``chamber_volume_rate`` (eq 7-8) and
    ``highfid.fluid.bulk_modulus`` (MODEL.md 2.14). Compiled (numba); no return value.

    Parameters
    ----------
    n : int
        Steps per revolution (``N_STEPS``).
    omega : float
        Shaft speed [rad/s].
    v_dead : float
        Dead volume of the chamber [m^3].
    area : float
        Piston area [m^2].
    r : float
        Pitch radius [m].
    tan_a : float
        tan of the swash angle [-] (full stroke).
    idx : float
        Plate indexing angle [rad].
    p_a, p_b : float
        Pressures of kidneys A and B [Pa, absolute].
    p_case : float
        Case pressure [Pa, absolute].
    g_leak : float
        Bore leakage conductance [m^3/(s Pa)] (``highfid.piston.bore_leakage_conductance``).
    b_liquid : float
        Bulk modulus of the air-free oil [Pa].
    eps0 : float
        Free-air volume fraction at atmospheric pressure [-].
    p_floor : float
        Vacuum floor of the fluid law [Pa].
    cq : float
        Cd sqrt(2 / rho) [m^1.5 / kg^0.5].
    dp_t : float
        Orifice transition pressure (laminar below) [Pa].
    a_kidney : float
        Full kidney area [m^2].
    c : float
        Cylinder port half-width [rad].
    h : float
        Kidney half-span [rad] (``highfid.valve_plate.kidney_half_span``).
    a_notch : float
        Notch root area [m^2].
    phi_n : float
        Notch length [rad].
    edge : float
        Edge smoothing of the port areas [rad].
    out_p : numpy.ndarray, shape (n,)
        Filled with the chamber pressure [Pa].
    out_qa, out_qb : numpy.ndarray, shape (n,)
        Filled with the flows into the chamber from kidneys A and B [m^3/s].

    Returns
    -------
    None
        The results are written into ``out_p``, ``out_qa`` and ``out_qb``.
    """
    dth = 2.0 * math.pi / n
    dt = dth / abs(omega)
    sec2 = 1.0 + tan_a * tan_a
    p = p_a
    for k in range(n):
        th = idx + dth * (k + 1)
        s, co = math.sin(th), math.cos(th)
        a_a = kidney_area(wrap_pi(th - idx), a_kidney, c, h, a_notch, phi_n, edge)[0]
        a_b = kidney_area(wrap_pi(th - math.pi - idx), a_kidney, c, h, a_notch, phi_n, edge)[0]
        dv = chamber_volume_rate(area, r, 0.0, tan_a, sec2, 0.0, s, co, omega)
        vol = chamber_volume(v_dead, area, r, 0.0, tan_a, tan_a, s)
        # g(x) = 0 rises with x: Newton, kept inside a bracket by bisection (a stiff
        # liquid and the square-root law of the orifice make plain Newton overshoot)
        reach = dt * bulk_modulus(max(p_a, p_b, p), b_liquid, eps0, p_floor)[0] / vol \
            * (abs(dv) + g_leak * abs(p - p_case)) + 1.0
        lo = min(p_a, p_b, p) - reach
        hi = max(p_a, p_b, p) + reach
        x = p
        g_last = 1e300
        for _ in range(80):
            qa, ga, _ka = orifice_flow(a_a, p_a - x, cq, dp_t)
            qb, gb, _kb = orifice_flow(a_b, p_b - x, cq, dp_t)
            bv = bulk_modulus(x, b_liquid, eps0, p_floor)[0] * dt / vol
            g = x - p - bv * (qa + qb - g_leak * (x - p_case) - dv)
            if g > 0.0:
                hi = x
            else:
                lo = x
            nxt = x - g / (1.0 + bv * (ga + gb + g_leak))
            if not lo < nxt < hi or abs(g) > 0.5 * g_last:     # no progress: bisect
                nxt = 0.5 * (lo + hi)
            g_last = abs(g)
            if abs(nxt - x) < 1.0:
                x = nxt
                break
            x = nxt
        p = x
        out_p[k] = p
        out_qa[k] = orifice_flow(a_a, p_a - p, cq, dp_t)[0]
        out_qb[k] = orifice_flow(a_b, p_b - p, cq, dp_t)[0]


@njit(cache=True)
def ring_sum(x, z, pitch, out):
    """out[k] = sum over the z pistons of x[k + i * pitch] (one pitch of the machine).

    Every piston sees the same history shifted by one pitch, so the machine's total
    (torque, flow) over one pitch is this ring sum of one chamber's revolution.

    Parameters
    ----------
    x : numpy.ndarray, shape (n,)
        One chamber's quantity over a revolution (any unit).
    z : int
        Number of pistons.
    pitch : int
        Samples per pitch (n // z).
    out : numpy.ndarray, shape (pitch,)
        Filled with the sum, same unit as ``x``.

    Returns
    -------
    None
        The result is written into ``out``.
    """
    n = x.size
    for k in range(pitch):
        acc = 0.0
        for i in range(z):
            acc += x[(k + i * pitch) % n]
        out[k] = acc


@njit(cache=True)
def pulsation(flow, dth, omega, gain, out):
    """Pressure [Pa] of a volume fed by ``flow`` [m^3/s] over one pitch (samples dth
    [rad] apart at shaft speed omega): gain * integral of (Q - mean Q) dt, zero mean;
    gain = B / V_side.

    The line's compressibility (MODEL.md 2.13, ``lines.pressure_rate``): dp/dt =
    (B / V) (Q - mean Q), with dt = dth / omega.

    Parameters
    ----------
    flow : numpy.ndarray, shape (m,)
        Flow into the volume over one pitch [m^3/s].
    dth : float
        Angle between samples [rad].
    omega : float
        Shaft speed [rad/s].
    gain : float
        B / V_side [Pa/m^3].
    out : numpy.ndarray, shape (m,)
        Filled with the pressure pulsation [Pa], zero mean.

    Returns
    -------
    None
        The result is written into ``out``.
    """
    m = flow.size
    mean = flow.mean()
    acc = 0.0
    for k in range(m):
        acc += (flow[k] - mean) * dth / omega
        out[k] = acc
    out -= out.mean()
    out *= gain


@njit(cache=True)
def motor_speed(n, omega0, delivered, v_dead, area, r, tan_b, idx, p_high, p_low, p_case,
                g_leak, b_liquid, eps0, p_floor, cq, dp_t, a_kidney, c, h, a_notch, phi_n,
                edge, z, out_p, out_qa, out_qb):
    """Motor speed [rad/s] at which its z chambers draw from the high side the flow the
    pump delivers into it (the side's mass balance, MODEL.md 2.13, with no valve open).

    One ``chamber_cycle`` at the guess ``omega0`` gives the draw Q_0 through kidney A. The
    draw is the displacement and the compression of the chambers that open to A, both
    per revolution, so both go with the speed; the bore leakage of the chambers over A,
    L = (z / 2) g_leak (p_high - p_case), does not. Hence

        omega = omega0 (Q_delivered - L) / (Q_0 - L),

    exact to first order in the guess's error. The pump's delivered flow carries its own
    compression loss (the carry-over of its dead volume, which its plate index and notch
    set), which the guess from the geometric displacement leaves out: at the nominal design the
    motor turns 0.9 % slower than the guess. The speed sets the slip of the pump against
    the motor, so how far the pump's pulsation drifts across a motor revolution
    (``ripple_beat.phase_series``).

    Parameters
    ----------
    n : int
        Steps per revolution.
    omega0 : float
        Guess of the motor speed [rad/s] (``surrogate.rom.ripple_inputs``).
    delivered : float
        The pump's mean flow into the high side [m^3/s].
    v_dead, area, r, tan_b, idx : float
        The motor's dead volume [m^3], piston area [m^2], pitch radius [m], tan of its
        swash angle [-] and plate index [rad].
    p_high, p_low, p_case : float
        Pressures of the high and low side and the case [Pa, absolute].
    g_leak : float
        A chamber's bore leakage conductance [m^3/(s Pa)].
    b_liquid, eps0, p_floor, cq, dp_t, a_kidney, c, h, a_notch, phi_n, edge : float
        As ``chamber_cycle``.
    z : int
        Number of pistons.
    out_p, out_qa, out_qb : numpy.ndarray, shape (n,)
        Work arrays (overwritten).

    Returns
    -------
    float
        The motor speed [rad/s], at least 1e-3 of the guess.
    """
    chamber_cycle(n, omega0, v_dead, area, r, tan_b, idx, p_high, p_low, p_case, g_leak,
                  b_liquid, eps0, p_floor, cq, dp_t, a_kidney, c, h, a_notch, phi_n, edge,
                  out_p, out_qa, out_qb)
    draw = z * out_qa.mean()
    leak = 0.5 * z * g_leak * (p_high - p_case)
    if draw - leak <= 0.0:
        return omega0
    return omega0 * max((delivered - leak) / (draw - leak), 1e-3)
