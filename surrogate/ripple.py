"""Torque ripple of a 9-piston swash-plate motor fed by a 9-piston pump (MODEL.md 6,
paper eq 1-8, 22-31).

The piston-resolved simulator is reduced to one chamber per machine and the loop's
high side:

1. Port transitions, resolved (``chamber_cycle.chamber_cycle``). Every piston of a
   machine sees the same pressure history, shifted by its pitch 2 pi / z. One chamber is
   carried through a revolution between two kidneys held at the loop pressures, with the
   simulator's own laws (``highfid.valve_plate.kidney_area`` for the notch and port areas,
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
   peak-to-peak is averaged over the relative phase (``ripple_beat``). The slip is the
   side's mass balance: the motor turns where its chambers draw what the pump's deliver
   (``chamber_cycle.motor_speed``), so the pump's compression loss, which its plate index
   sets, slows the motor (0.9-1.2 % at the nominal design against 0.08 % from the
   geometric displacement less the bore leakage) and lets the pump's pulsation drift
   further across a motor revolution: the reduced model's ripple then moves with the
   index by 0.24 pp from -2 to +2 deg at the nominal design (the full model's 0.28;
   0.18 with the geometric slip).
4. The low side: the pump's intake and the motor's outlet flow into a line that the
   charge node feeds through check valve 2 and the flushing orifice drains
   (``low_side``); the valve shuts where the side would rise and opens where it would
   dip, so the pulsation is a third of a capacitive one. The motor's pistons over the
   low kidney turn it with the opposite sign.
5. The servo's breathing (``servo_breathing``): at full stroke the pump's swivel moment
   pulses z times a revolution and moves the servo piston on its end stop, and the
   chamber the spool feeds breathes in and out of the charge node, which feeds the low
   side. The flow is drawn from the charge node in the low side's solve.

The torque's peak-to-peak is taken over the shaft's mean torque, the pistons' less the
slippers' viscous drag (paper eq 24-25; 2 % at 1525 rpm).

Two coefficients are fitted (``surrogate.rom``): the weight of the high side's
pulsation (``k_line``) and a factor on the motor's own ripple (``k_motor``: chiefly the
first-order bias of ``N_STEPS``). On the 340 training designs of the seed-21 set they
came to 1.08 and 1.03, the fit's R^2 0.9833 (1.03 / 1.05 and 0.9820 without the servo's
breathing, 1.13 / 1.15 and 0.968 before the slip and the drag were in).

What the reduction still leaves out, measured against the full model (issue 37): part of
the end stop's effect. Over the 340 training designs the full model's ripple rises by
0.085 pp (sd 0.029) with a stop 20 times as stiff (1e9 for 5e7 N/m), more at high speed
and with long notches; at four designs of the check set v300's corner of 1800 rpm,
600 psi and the longest notch (58 and 30 at plate index +2 deg, 90 and 140 at -2) by
0.23, 0.20, 0.25 and 0.19 pp. The stop acts through the low side: in the full model at
design 90 the pump-locked torque moves with the stop as -0.74 N m/bar times the
pump-locked low-side pressure (the motor's sensitivity, 0.77), which the breathing
raises from 0.209 to 0.339 bar peak to peak. At the fitted coefficients the breathing
lowers the reduced model's ripple at the four by 0.16, 0.14, 0.15 and 0.14 pp (60-77 %
of the stop's effect), and its pump-locked torque follows the full model's in shape
(correlation 0.99 with and without, 0.819 against 0.808 N m peak to peak at design
90), its breathing flow 25 % larger there (6.4 against 5.1 l/min) and the low-side change
it causes 13 % larger. Left: with the stiff stop the full model's ripple
moves with the index at that corner by 0.2 pp more than the reduced model's (2.883 against
2.788 % at 58, 3.335 against 3.437 % at 90, the reduced model without the breathing).
Not the plate's own motion on the stop (the servo piston's 10-15 um over the arm):
carried into the pump's chamber cycle (its volume and rate at the moving angle, two
passes with the moment; tried, not kept) it moved the ripple at design 58 by 0.005 pp,
and the training fit's R^2 from 0.9835 to 0.9826.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from highfid.params import Z_PISTONS

from .chamber_cycle import chamber_cycle, motor_speed, pulsation, ring_sum
from .low_side import low_side_pulsation
from .servo_breathing import breathing_flow, swivel_moment_wave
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
motor's own ripple at the nominal design is 1.618 % at 360 steps, 1.654 at 720, 1.681 at
1440, 1.694 at 2880, 1.700 at 5760; the 5 % bias is a factor that ``k_motor`` takes up
(the fit's R^2 on the 340 training designs of the seed-21 set is 0.9820 at 360 and at
720 steps, 0.9815 at 1440), at half the cost."""
N_PHASE = 8
"""Relative phases of the pump's pulsation averaged over (``beat_ripple``)."""

# columns of the per-design rows of ``ripple_kernel``
RIPPLE_FIELDS = ("dp", "p_low", "p_case", "b_liquid", "air_fraction", "cq", "dp_t",
                 "a_kidney", "half_port", "half_span", "a_notch", "notch_length", "edge",
                 "b_line", "v_side",
                 "p_omega", "p_vd", "p_area", "p_r", "p_tan", "p_idx", "p_gl",
                 "m_omega", "m_vd", "m_area", "m_r", "m_tan", "m_idx", "m_gl", "m_drag",
                 "v_charge", "q_charge", "cv_crack", "cv_band", "cv_area", "cv_w",
                 "fl_shift", "fl_band", "fl_area", "fl_w", "cr_set", "cr_grad", "rl_w",
                 "s_arm", "s_area", "s_knet", "s_mass", "s_damp", "s_kq", "s_cfed",
                 "s_cdrained", "p_e")


@njit(cache=True)
def machine_waves(row, n, p_floor, z, pr, qa, qb, tq_i, tq, sens, flow, own, pump, own_2,
                  pump_2, servo):
    """The two machines of one design at steady full stroke (``ripple_kernel``'s first
    half): the resolved chamber of the pump, then the motor at the speed where it draws
    what the pump delivers (``chamber_cycle.motor_speed``), summed over their pistons.

    Fills, over one pitch: the motor's torque ``tq`` [N m] (paper eq 22, 30-31: a piston
    gives A (p_i - p_case) R tan(beta) cos(phi_i)) and its sensitivity to the high side's
    pressure ``sens`` [m^3]; the high side's pulsation from the motor's draw ``own`` and
    the pump's delivery ``pump`` [Pa] (``chamber_cycle.pulsation``); the flows into the
    low side from the motor's outlet ``own_2`` and the pump's intake ``pump_2`` [m^3/s].
    the flow the servo's fed chamber draws from the charge node under the pump's swivel
    moment ``servo`` [m^3/s] (``servo_breathing``). ``pr``, ``qa``, ``qb``, ``tq_i`` (n)
    and ``flow`` (n / z) are work arrays.

    Parameters
    ----------
    row : numpy.ndarray, shape (len(RIPPLE_FIELDS),)
        One design's row (``surrogate.rom.ripple_inputs``), SI.
    n : int
        Steps per revolution, a multiple of ``z``.
    p_floor : float
        Vacuum floor of the fluid law [Pa].
    z : int
        Number of pistons per machine.
    pr, qa, qb, tq_i, tq, sens, flow, own, pump, own_2, pump_2, servo : numpy.ndarray
        Work and output arrays (above).

    Returns
    -------
    omega_m : float
        The motor's speed [rad/s].
    drag : float
        The slipper drag on its shaft [N m] (paper eq 24-25), which its mean torque loses.
    """
    (dp, p_low, p_case, bl, eps, cq, dpt, ak, c, h, an, phn, edge, b_line, v_side,
     wp, p_vd, p_area, p_r, p_tan, p_idx, p_gl,
     wm, m_vd, m_area, m_r, m_tan, m_idx, m_gl, m_drag) = row[:30]
    s_arm, s_area, s_knet, s_mass, s_damp, s_kq, s_cfed, s_cdrained, p_e = row[43:52]
    m = n // z
    dth = 2.0 * math.pi / n
    p_high = p_low + dp
    gain = b_line / v_side
    # pump: kidney B high (its delivery), flow delivered into side 1, drawn from side 2
    chamber_cycle(n, wp, p_vd, p_area, p_r, p_tan, p_idx, p_low, p_high, p_case, p_gl,
                  bl, eps, p_floor, cq, dpt, ak, c, h, an, phn, edge, pr, qa, qb)
    ring_sum(qb, z, m, flow)
    flow *= -1.0
    delivered = flow.mean()
    pulsation(flow, dth, wp, gain, pump)
    ring_sum(qa, z, m, pump_2)
    pump_2 *= -1.0
    swivel_moment_wave(pr, p_idx, p_area, p_r, p_e, p_tan, p_case, z, tq_i, flow)
    breathing_flow(flow, z * wp, s_arm, s_area, s_knet, s_mass, s_damp, s_kq, dpt, s_cfed,
                   s_cdrained, servo)
    # motor: kidney A high (its intake); its speed where it draws what the pump
    # delivers (``motor_speed``), then the torque of every piston, the flow drawn
    # from side 1 and returned into side 2
    wm = motor_speed(n, wm, delivered, m_vd, m_area, m_r, m_tan, m_idx, p_high, p_low,
                     p_case, m_gl, bl, eps, p_floor, cq, dpt, ak, c, h, an, phn, edge,
                     z, pr, qa, qb)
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
    drag = m_drag * wm
    return wm, drag


@njit(cache=True)
def operating_point(P, n, p_floor, z):
    """The motor's speed [rad/s] and mean shaft torque [N m] per design (rows of ``P`` in
    ``RIPPLE_FIELDS`` order) at steady full stroke, as ``ripple_kernel`` weighs them: the
    speed sets the pump's slip against the motor, the torque the ripple's denominator.

    Parameters
    ----------
    P : numpy.ndarray, shape (n_designs, len(RIPPLE_FIELDS))
        Per-design rows (``surrogate.rom.ripple_inputs``), SI.
    n : int
        Steps per revolution (``N_STEPS``).
    p_floor : float
        Vacuum floor of the fluid law [Pa].
    z : int
        Number of pistons per machine.

    Returns
    -------
    numpy.ndarray, shape (n_designs, 2)
        Columns: the motor's speed [rad/s], its mean shaft torque [N m].
    """
    m = n // z
    pr, qa, qb, tq_i = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    tq, sens, flow, own, pump = np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    own_2, pump_2, servo = np.empty(m), np.empty(m), np.empty(m)
    out = np.empty((P.shape[0], 2))
    for j in range(P.shape[0]):
        wm, drag = machine_waves(P[j], n, p_floor, z, pr, qa, qb, tq_i, tq, sens, flow, own,
                                 pump, own_2, pump_2, servo)
        out[j, 0] = wm
        out[j, 1] = tq.mean() - drag
    return out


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
    own_2, pump_2, servo, draw = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    high, flow_2, low = np.empty(m * z), np.empty(m), np.empty(m)
    still = np.zeros(m)
    for j in range(P.shape[0]):
        (dp, p_low, p_case, bl, eps, cq, dpt, ak, c, h, an, phn, edge, b_line, v_side,
         wp, _, _, _, _, _, _, _, _, _, _, _, _, _, _,
         v_c, q_c, cv_crack, cv_band, cv_area, cv_w, fl_shift, fl_band, fl_area, fl_w,
         cr_set, cr_grad, rl_w) = P[j][:43]
        p_high = p_low + dp
        wm, drag = machine_waves(P[j], n, p_floor, z, pr, qa, qb, tq_i, tq, sens, flow, own,
                                 pump, own_2, pump_2, servo)
        n_w = weights.shape[0]
        for w in range(n_w):
            out[j, w] = 0.0
        for ph in range(n_phase):
            phase_series(own, pump, wp / wm, ph, n_phase, z, high)
            phase_series(own_2, pump_2, wp / wm, ph, n_phase, 1, flow_2)
            flow_2 -= flow_2.mean()
            phase_series(still, servo, wp / wm, ph, n_phase, 1, draw)
            low_side_pulsation(flow_2, draw, dth / wm, v_side, v_c, bl, eps, p_floor,
                               p_high,
                               p_low, p_case, q_c, cv_crack, cv_band, cv_area, cv_w,
                               fl_shift, fl_band, fl_area, fl_w, cr_set, cr_grad, rl_w, cq,
                               dpt, low)
            for w in range(n_w):
                out[j, w] += beat_ripple(tq, sens, high, low, drag, weights[w, 0],
                                         weights[w, 1], weights[w, 2]) / n_phase
