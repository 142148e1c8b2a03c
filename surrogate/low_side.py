"""The low side of the loop under the machines' flow ripple: the charge circuit holds it
through a check valve, which only ever feeds it (MODEL.md 2.5, 2.7; ``highfid.circuit``).

The reduced ripple once held the low side at a constant charge pressure. In the full
model it is a line volume fed by the charge node through check valve 2 (one way, from the
charge node into the side), drained by the loop-flushing orifice, with the charge node a
small volume of its own behind the charge relief. The pump's intake and the motor's
outlet flow pulsate at the piston pitch, so the check valve opens and shuts within a
pitch (its flow swings from 0 to 1.5 times its mean on a small line): the low side's
pulsation is clipped where it would dip, and its torque (the motor's pistons over the
low kidney, the opposite sign of the high side's) is a third of what a purely
capacitive low side would give. Two nodes, their pressure laws
(``highfid.lines.pressure_rate``: V / B dp/dt = net inflow):

    V_side / B(p_2) dp_2/dt = Q_2(t) + Q_cv(p_c, p_2) - Q_flush(p_1, p_2)
    V_c / B(p_c)    dp_c/dt = Q_cp - Q_relief(p_c - p_case) - Q_cv(p_c, p_2)

with the simulator's own valve laws (``highfid.check_valve.check_valve_flow``,
``highfid.flushing.flushing_flow``, ``highfid.relief.relief_flow``), integrated by
implicit Euler over the machines' flow waveform ``Q_2`` until it repeats.
"""
from __future__ import annotations

from numba import njit

from highfid.check_valve import check_valve_flow
from highfid.flushing import flushing_flow
from highfid.fluid import bulk_modulus
from highfid.relief import relief_flow


N_PASS = 2
"""Pitches of the flow waveform integrated; the last is recorded. The nodes start at
rest (``steady_low_side``) and settle within the first pitch: on the 340 training
designs of the issue-37 data set, 2, 3 and 5 passes give the fitted reduced model the
same ripple rms (0.0440 pp)."""
N_SUB = 2
"""Implicit-Euler sub-steps per sample of the waveform (1 degree of the motor): the
check valve's time constant, V_side / B over its conductance, is about half a sample,
and the machines' flow spikes at the port transitions last three samples. One sub-step
gives a ripple rms of 0.0444 pp on those designs, two and four 0.0440."""


@njit(cache=True)
def steady_low_side(p_high, p_guess, p_case, q_charge, crack, cv_band, cv_area, cv_w,
                    shift, sh_band, fl_area, sh_w, cr_set, cr_grad, rl_w, cq, dp_t):
    """The low side and the charge node at rest [Pa, Pa]: the check valve passes what the
    flushing orifice drains, the charge relief the rest of the charge pump's flow.

    Parameters
    ----------
    p_high : float
        High side [Pa, absolute] (the shuttle's other side).
    p_guess : float
        A first guess of the low side [Pa, absolute].
    p_case : float
        Case pressure [Pa, absolute].
    q_charge : float
        Charge pump delivery [m^3/s].
    crack, cv_band, cv_area, cv_w : float
        Check valve: cracking pressure [Pa], opening band [Pa], full area [m^2], corner
        blend [-] (``check_valve_flow``).
    shift, sh_band, fl_area, sh_w : float
        Shuttle and flushing orifice: shift pressure [Pa], band [Pa], area [m^2], corner
        blend [-] (``flushing_flow``).
    cr_set, cr_grad, rl_w : float
        Charge relief: cracking pressure over case [Pa], gradient [m^3/(s Pa)], corner [Pa].
    cq, dp_t : float
        Orifice coefficient [m^1.5/kg^0.5] and laminar transition [Pa] (eq 3).

    Returns
    -------
    p_low, p_charge : float
        The low side and the charge node [Pa, absolute].
    """
    p2 = p_guess
    pc = p_guess
    q_last = -1.0
    for _ in range(4):
        q_f = flushing_flow(p_high, p2, p_case, shift, sh_band, fl_area, cq, dp_t, sh_w)[0]
        if q_f == q_last:          # the same flushing flow gives the same nodes again
            break
        q_last = q_f
        # the relief takes the rest: invert its law by bisection on p_c - p_case
        lo, hi = 0.0, cr_set + 10.0 * (q_charge + 1e-12) / cr_grad + 1e6
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            if relief_flow(mid, cr_set, cr_grad, rl_w)[0] > q_charge - q_f:
                hi = mid
            else:
                lo = mid
        pc = p_case + 0.5 * (lo + hi)
        # the check valve passes the flushing flow: invert its law on p_c - p_2
        lo, hi = 0.0, pc - p_case
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            if check_valve_flow(pc, pc - mid, crack, cv_band, cv_area, cq, dp_t, cv_w)[0] \
                    > q_f:
                hi = mid
            else:
                lo = mid
        p2 = pc - 0.5 * (lo + hi)
    return p2, pc


@njit(cache=True)
def steady_low_sides(P, out):
    """``steady_low_side`` over designs: row j of ``P`` holds its 17 arguments in order;
    the low side [Pa, absolute] goes to ``out[j]``. Compiled; no return value.

    Parameters
    ----------
    P : numpy.ndarray, shape (n, 17)
        (p_high, p_guess, p_case, q_charge, crack, cv_band, cv_area, cv_w, shift, sh_band,
        fl_area, sh_w, cr_set, cr_grad, rl_w, cq, dp_t) per design, SI.
    out : numpy.ndarray, shape (n,)
        Filled with the low side [Pa].

    Returns
    -------
    None
        The result is written into ``out``.
    """
    for j in range(P.shape[0]):
        r = P[j]
        out[j] = steady_low_side(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9],
                                 r[10], r[11], r[12], r[13], r[14], r[15], r[16])[0]


@njit(cache=True)
def low_side_pulsation(flow, draw, dt, v_side, v_charge, b_liquid, eps0, p_floor, p_high,
                       p_guess, p_case, q_charge, crack, cv_band, cv_area, cv_w, shift,
                       sh_band, fl_area, sh_w, cr_set, cr_grad, rl_w, cq, dp_t, out):
    """Pulsation of the low side [Pa, zero mean] under the machines' flow into it.

    ``flow`` [m^3/s] is the pump's intake and the motor's outlet into the low side over
    one period (one pitch: the two machines turn at the same speed but for the motor's
    slip, so their sum repeats every pitch at a given relative phase), samples ``dt``
    [s] apart, zero mean (the machines' pulsation; the mean
    exchange is the flushing and charge flows of ``steady_low_side``). The two nodes of
    the module docstring start at rest, run ``N_PASS`` times over the waveform by
    implicit Euler (``N_SUB`` sub-steps a sample, a 2 x 2 Newton per step, the bulk
    moduli at the step's start); the last pass is returned. Compiled; no return value.

    Parameters
    ----------
    flow : numpy.ndarray, shape (m,)
        Flow into the low side from the machines, zero mean [m^3/s].
    draw : numpy.ndarray, shape (m,)
        Flow drawn from the charge node besides the check valve's [m^3/s]: the servo's
        fed chamber breathing at full stroke (``servo_breathing``), zero mean.
    dt : float
        Time between samples [s].
    v_side, v_charge : float
        Volumes of the low side (line and the open chambers) and the charge node [m^3].
    b_liquid, eps0, p_floor : float
        The fluid law (``highfid.fluid.bulk_modulus``): air-free bulk modulus [Pa],
        free-air fraction [-], vacuum floor [Pa].
    p_high, p_guess, p_case, q_charge, crack, cv_band, cv_area, cv_w, shift, sh_band,
    fl_area, sh_w, cr_set, cr_grad, rl_w, cq, dp_t : float
        As ``steady_low_side``.
    out : numpy.ndarray, shape (m,)
        Filled with the low side's pressure less its mean [Pa].

    Returns
    -------
    None
        The result is written into ``out``.
    """
    m = flow.size
    p2, pc = steady_low_side(p_high, p_guess, p_case, q_charge, crack, cv_band, cv_area,
                             cv_w, shift, sh_band, fl_area, sh_w, cr_set, cr_grad, rl_w,
                             cq, dp_t)
    h = dt / N_SUB
    for pas in range(N_PASS):
        for k in range(m):
            q_k = flow[k]
            for _ in range(N_SUB):
                c2 = v_side / bulk_modulus(p2, b_liquid, eps0, p_floor)[0] / h
                cc = v_charge / bulk_modulus(pc, b_liquid, eps0, p_floor)[0] / h
                x2, xc = p2, pc
                for _ in range(30):
                    q_cv, dcv_c, dcv_2 = check_valve_flow(xc, x2, crack, cv_band, cv_area,
                                                          cq, dp_t, cv_w)
                    q_f, _dfh, df_2 = flushing_flow(p_high, x2, p_case, shift, sh_band,
                                                    fl_area, cq, dp_t, sh_w)
                    q_r, dr = relief_flow(xc - p_case, cr_set, cr_grad, rl_w)
                    r1 = c2 * (x2 - p2) - (q_k + q_cv - q_f)
                    r2 = cc * (xc - pc) - (q_charge - q_r - q_cv - draw[k])
                    j11 = c2 - dcv_2 + df_2
                    j12 = -dcv_c
                    j21 = dcv_2
                    j22 = cc + dr + dcv_c
                    det = j11 * j22 - j12 * j21
                    d2 = (r1 * j22 - r2 * j12) / det
                    dc = (j11 * r2 - j21 * r1) / det
                    # the check valve's kink makes a full Newton step overshoot: cap it
                    cap = 0.2e5
                    d2 = max(-cap, min(cap, d2))
                    dc = max(-cap, min(cap, dc))
                    x2 -= d2
                    xc -= dc
                    if abs(d2) < 0.1 and abs(dc) < 0.1:
                        break
                p2, pc = x2, xc
            if pas == N_PASS - 1:
                out[k] = p2
    out -= out.mean()

