"""Torque ripple of a 9-piston swash-plate motor fed by a 9-piston pump (MODEL.md 6,
paper eq 1-8, 22-31).

The piston-resolved simulator is reduced to one chamber per machine and the loop's
high side:

1. Port transitions, resolved (``chamber_cycle``). Every piston of a machine sees the
   same pressure history, shifted by its pitch 2 pi / z. One chamber is carried through
   a revolution between two kidneys held at the loop pressures, with the simulator's own
   laws (``highfid.valve_plate.kidney_area`` for the notch and port areas,
   ``highfid.orifice.orifice_flow``, ``highfid.piston`` for the volume and its rate,
   ``highfid.fluid.bulk_modulus``): ``V / B dp/dt = Q_A + Q_B - Q_leak - dV/dt``
   (eq 8), integrated by implicit Euler in the shaft angle. This carries both the
   compressibility lag of a transition and the throttling of the displacement flow
   through the notch (which grows with speed and notch length and shortens the torque
   dips), which a closed-form lag (``transition_lag``) misses.
2. Motor torque: the sum over the z pistons of A (p_i - p_case) R tan(beta) cos(phi_i)
   (eq 22, 30-31); for an ideal fluid its peak-to-peak over mean is the kinematic ripple
   (``ideal_ripple_ratio``).
3. Line pulsation: the high side's pressure follows the pump's delivered and the
   motor's drawn flow waveforms (sums over the pistons of the chamber's port flow) as
   dp_1 = (B / V_side) * integral of (Q - mean Q) dt. The pump turns faster than the motor
   by its slip, so the pump's part arrives at every phase; the CTQ's per-revolution
   peak-to-peak is averaged over the relative phase (``ripple_beat``).
4. The low side: the pump's intake and the motor's outlet flow into a line that the
   charge node feeds through check valve 2 and the flushing orifice drains
   (``low_side``); the valve shuts where the side would rise and opens where it would
   dip, so the pulsation is a third of a capacitive one. The motor's pistons over the
   low kidney turn it with the opposite sign.

Two coefficients are fitted (``surrogate.rom``): the weight of the high side's
pulsation (``k_line``: the line's distributed dynamics) and a factor on the motor's own
ripple (``k_motor``: its coupling to the shaft and the kidneys, which this reduction
holds at fixed pressure).

What the reduction leaves out, measured against the full model (issue 37): the swash
moment's ripple drives the servo piston on its end stop, whose chambers breathe in and
out of the charge node (5-7 l/min peak to peak at full stroke); with a stiff end stop
the full model's ripple rises by 0.08-0.18 pp. Modelled one way (the charge node held at
its mean for the servo), that path reproduced the flow to 10 % and the ripple's change
to half, and worsened the fit (training rms 0.044 -> 0.049 pp): the servo's chambers and
the charge node would have to be solved together.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from highfid.fluid import bulk_modulus
from highfid.orifice import orifice_flow
from highfid.params import Z_PISTONS
from highfid.piston import chamber_volume, chamber_volume_rate
from highfid.valve_plate import kidney_area, wrap_pi

from .low_side import low_side_pulsation
from .ripple_beat import beat_ripple, phase_series

Z = Z_PISTONS


def ideal_ripple_ratio(z: int = Z) -> float:
    """Peak-to-peak over mean of the ideal flow or torque of ``z`` pistons [-].

    The kinematic ripple of an ideal (incompressible, sharp-timed) machine: each piston
    delivers q_i = max(0, sin(theta + 2 pi i / z)) (paper eq 8's displacement rate, or
    eq 22's torque arm, over its high-pressure half-turn). For z >= 2 the sines sum to
    zero, so the total is half the sum of |sin|; |sin| has period pi, and the z pistons
    fall on an even pitch of pi / z (odd z) or in z / 2 coinciding pairs at pitch
    2 pi / z (even z). N = z (odd) or z / 2 (even) half-sines at pitch pi / N sum, over
    one pitch 0 <= phi <= pi / N, to cos(phi - pi / (2N)) / sin(pi / (2N)): maximum
    1 / sin(pi / (2N)), minimum cot(pi / (2N)), mean 2N / pi, hence

        (max - min) / mean = (pi / (2N)) tan(pi / (4N)),

    i.e. (pi / (2z)) tan(pi / (4z)) for odd z and (pi / z) tan(pi / (2z)) for even z
    (the textbook flow-ripple formulas of axial-piston machines). For z = 1 the sines
    do not cancel: one half-sine swings from 0 to 1 about a mean of 1 / pi, a ratio of
    pi.

    Parameters
    ----------
    z : int, default ``Z`` (9)
        Number of pistons, >= 2 for the formula to hold.

    Returns
    -------
    float
        Peak-to-peak over mean [-] (multiply by 100 for %).

    Raises
    ------
    ValueError
        ``z`` < 1.

    Examples
    --------
    One piston: pi.

    >>> round(ideal_ripple_ratio(1), 6), round(math.pi, 6)
    (3.141593, 3.141593)

    Nine pistons: (pi / 18) tan(pi / 36) = 0.174533 * 0.087489 = 0.015270, i.e.
    1.527 %, an odd number of pistons halving the pitch of the ripple; two pistons
    (|sin|: peak 1, mean 2 / pi) give pi / 2:

    >>> round(ideal_ripple_ratio(9) * 100, 3)
    1.527
    >>> round(ideal_ripple_ratio(2), 6), round(math.pi / 2, 6)
    (1.570796, 1.570796)

    The same for nine pistons from the sum of the half-sines itself, sampled on a grid
    that holds every dead centre (multiples of pi / 18):

    >>> th = np.linspace(0.0, 2.0 * np.pi, 36 * 2000 + 1)
    >>> q = sum(np.maximum(np.sin(th + 2.0 * np.pi * i / 9), 0.0) for i in range(9))
    >>> round(float((q.max() - q.min()) / q.mean()), 5), round(ideal_ripple_ratio(9), 5)
    (0.01527, 0.01527)
    """
    if z < 1:
        raise ValueError(f"number of pistons must be >= 1, got {z}")
    if z == 1:
        return math.pi
    if z % 2:
        return math.pi / (2 * z) * math.tan(math.pi / (4 * z))
    return math.pi / z * math.tan(math.pi / (2 * z))


# --- resolved port transitions (one chamber per machine) ----------------------------------
N_STEPS = 360
"""Implicit-Euler steps per revolution of ``chamber_cycle`` (1 deg). First order: the
motor's own ripple at a nominal design is 1.489 % at 360 steps, 1.526 at 720, 1.563 at
2880, 1.570 at 5760; the 5 % bias is a factor that ``k_motor`` takes up (fitted R^2 on
the 995 designs of the issue-7 data set 0.959 at 360 and 0.957 at 720 steps), at half
the cost."""
N_PHASE = 8
"""Relative phases of the pump's pulsation averaged over (``beat_ripple``)."""

# columns of the per-design rows of ``ripple_kernel``
RIPPLE_FIELDS = ("dp", "p_low", "p_case", "b_liquid", "air_fraction", "cq", "dp_t",
                 "a_kidney", "half_port", "half_span", "a_notch", "notch_length", "edge",
                 "b_line", "v_side",
                 "p_omega", "p_vd", "p_area", "p_r", "p_tan", "p_idx", "p_gl",
                 "m_omega", "m_vd", "m_area", "m_r", "m_tan", "m_idx", "m_gl",
                 "v_charge", "q_charge", "cv_crack", "cv_band", "cv_area", "cv_w",
                 "fl_shift", "fl_band", "fl_area", "fl_w", "cr_set", "cr_grad", "rl_w")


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
        full = a_kidney + a_notch
        if (a_a == full and a_b == 0.0) or (a_b == full and a_a == 0.0):
            # wholly over one kidney's full opening: the chamber is at its pressure (the
            # throttling of the displacement flow there is below 1e-4 of dp) and passes
            # the displacement and leakage flow
            p = p_a if a_a == full else p_b
            q = dv + g_leak * (p - p_case)
            out_p[k] = p
            out_qa[k] = q if a_a == full else 0.0
            out_qb[k] = q if a_b == full else 0.0
            continue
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
def ripple_kernel(P, weights, n, n_phase, p_floor, z, out):
    """Torque ripple [-] per design (rows of P in ``RIPPLE_FIELDS`` order): the resolved
    chamber of pump and motor (``chamber_cycle``), the motor torque and the flows summed
    over the pistons, the high side's pulsation (``pulsation``), the low side's
    (``low_side.low_side_pulsation``), the peak-to-peak per revolution averaged over the
    relative phase of the pump (``beat_ripple``), once per row of ``weights``: the
    chamber cycles and the low side are solved once and weighed as many times.

    Torque of a piston A (p_i - p_case) R tan(beta) cos(phi_i) (paper eq 22, 30-31).

    Parameters
    ----------
    P : numpy.ndarray, shape (n_designs, len(RIPPLE_FIELDS))
        Per-design rows in ``RIPPLE_FIELDS`` order, SI (``surrogate.rom.ripple_inputs``).
    weights : numpy.ndarray, shape (c, 3)
        Rows (k_line, k_motor, k_low) of ``beat_ripple``: the fitted coefficients and 1
        give the reduced model's ripple; ``ripple_beat.RIPPLE_PARTS`` its parts [-].
    n : int
        Steps per revolution (``N_STEPS``), a multiple of ``z``.
    n_phase : int
        Relative phases averaged over (``N_PHASE``).
    p_floor : float
        Vacuum floor of the fluid law [Pa].
    z : int
        Number of pistons per machine.
    out : numpy.ndarray, shape (n_designs, c)
        Filled with the torque ripple [-] (peak-to-peak over mean), a column per row of
        ``weights``.

    Returns
    -------
    None
        The result is written into ``out``.
    """
    m = n // z
    dth = 2.0 * math.pi / n
    pr, qa, qb = np.empty(n), np.empty(n), np.empty(n)
    tq_i, tq = np.empty(n), np.empty(m)
    flow, own, pump, sens = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    own_2, pump_2 = np.empty(m), np.empty(m)
    high, flow_2, low = np.empty(m * z), np.empty(m), np.empty(m)
    for j in range(P.shape[0]):
        (dp, p_low, p_case, bl, eps, cq, dpt, ak, c, h, an, phn, edge, b_line, v_side,
         wp, p_vd, p_area, p_r, p_tan, p_idx, p_gl,
         wm, m_vd, m_area, m_r, m_tan, m_idx, m_gl,
         v_c, q_c, cv_crack, cv_band, cv_area, cv_w, fl_shift, fl_band, fl_area, fl_w,
         cr_set, cr_grad, rl_w) = P[j]
        p_high = p_low + dp
        gain = b_line / v_side
        # motor: kidney A high (its intake), torque of every piston, flow drawn from side 1,
        # flow returned into side 2
        chamber_cycle(n, wm, m_vd, m_area, m_r, m_tan, m_idx, p_high, p_low, p_case, m_gl,
                      bl, eps, p_floor, cq, dpt, ak, c, h, an, phn, edge, pr, qa, qb)
        for k in range(n):
            th = m_idx + dth * (k + 1)
            tq_i[k] = m_area * (pr[k] - p_case) * m_r * m_tan * math.cos(th)
        ring_sum(tq_i, z, m, tq)
        for k in range(m):
            sens[k] = tq[k] / dp
        ring_sum(qa, z, m, flow)
        flow *= -1.0
        pulsation(flow, dth, wm, gain, own)
        ring_sum(qb, z, m, own_2)
        own_2 *= -1.0
        # pump: kidney B high (its delivery), flow delivered into side 1, drawn from side 2
        chamber_cycle(n, wp, p_vd, p_area, p_r, p_tan, p_idx, p_low, p_high, p_case, p_gl,
                      bl, eps, p_floor, cq, dpt, ak, c, h, an, phn, edge, pr, qa, qb)
        ring_sum(qb, z, m, flow)
        flow *= -1.0
        pulsation(flow, dth, wp, gain, pump)
        ring_sum(qa, z, m, pump_2)
        pump_2 *= -1.0
        n_w = weights.shape[0]
        for w in range(n_w):
            out[j, w] = 0.0
        for ph in range(n_phase):
            phase_series(own, pump, wp / wm, ph, n_phase, z, high)
            phase_series(own_2, pump_2, wp / wm, ph, n_phase, 1, flow_2)
            flow_2 -= flow_2.mean()
            low_side_pulsation(flow_2, dth / wm, v_side, v_c, bl, eps, p_floor, p_high,
                               p_low, p_case, q_c, cv_crack, cv_band, cv_area, cv_w,
                               fl_shift, fl_band, fl_area, fl_w, cr_set, cr_grad, rl_w, cq,
                               dpt, low)
            for w in range(n_w):
                out[j, w] += beat_ripple(tq, sens, high, low, weights[w, 0], weights[w, 1],
                                         weights[w, 2]) / n_phase
