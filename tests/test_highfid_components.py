"""Components one by one: orifice, valves, fluid, kinematics, moment, torque, Jacobian."""
import math

import numpy as np
import pytest

from highfid import Params, circuit as C, layout as L
from highfid.pack import pack
from highfid.check_valve import check_valve_flow
from highfid.flushing import flushing_flow
from highfid.fluid import bulk_modulus
from highfid.orifice import orifice_flow
from highfid.piston import chamber_volume_rate
from highfid.relief import relief_flow
from highfid.simulate import initial_state
from highfid.smooth import SMOOTHING

RHO = 870.0
CQ = 0.7 * math.sqrt(2 / RHO)
Z = 9
W_CHECK = SMOOTHING.check_band
FLOOR = SMOOTHING.vacuum_floor_pa


def test_orifice_is_eq3_when_turbulent_and_linear_near_zero():
    a, dpt = 2e-6, 1e4
    for dp in (5e5, 5e6, 2e7):
        q, _, _ = orifice_flow(a, dp, CQ, dpt)
        assert q == pytest.approx(0.7 * a * math.sqrt(2 * dp / RHO), rel=1e-3)
        assert orifice_flow(a, -dp, CQ, dpt)[0] == pytest.approx(-q)
    q1, g1, _ = orifice_flow(a, 1.0, CQ, dpt)
    q2, _, _ = orifice_flow(a, 2.0, CQ, dpt)
    assert q2 / q1 == pytest.approx(2.0, rel=1e-6)           # laminar: Q proportional to dp
    h = 1e-3
    fd = (orifice_flow(a, 1e5 + h, CQ, dpt)[0] - orifice_flow(a, 1e5 - h, CQ, dpt)[0]) / (2 * h)
    assert orifice_flow(a, 1e5, CQ, dpt)[1] == pytest.approx(fd, rel=1e-6)


def test_check_valve_cracks_and_only_passes_forward():
    crack, band, area = 0.3e5, 0.5e5, 50e-6
    # shut at the cracking pressure itself, not only below the blend
    assert check_valve_flow(17e5, 17e5 - crack, crack, band, area, CQ, 1e4, W_CHECK)[0] == 0.0
    assert check_valve_flow(17e5, 17e5 - 0.2e5, crack, band, area, CQ, 1e4, W_CHECK)[0] == 0.0
    assert check_valve_flow(17e5, 100e5, crack, band, area, CQ, 1e4, W_CHECK)[0] == 0.0
    q_mid = check_valve_flow(17e5, 17e5 - 0.55e5, crack, band, area, CQ, 1e4, W_CHECK)[0]
    q_full = check_valve_flow(17e5, 15e5, crack, band, area, CQ, 1e4, W_CHECK)[0]
    assert 0 < q_mid < q_full
    assert q_full == pytest.approx(0.7 * area * math.sqrt(2 * 2e5 / RHO), rel=0.01)


def test_relief_has_a_cracking_point_and_a_linear_gradient():
    crack, k = 320e5, 1e-9
    assert relief_flow(315e5, crack, k, 0.2e5)[0] == 0.0
    assert relief_flow(crack, crack, k, 0.2e5)[0] == 0.0        # shut up to cracking
    q1 = relief_flow(325e5, crack, k, 0.2e5)[0]
    q2 = relief_flow(330e5, crack, k, 0.2e5)[0]
    assert q1 == pytest.approx(k * 5e5, rel=1e-9)
    assert (q2 - q1) / 5e5 == pytest.approx(k, rel=1e-9)


def test_shuttle_shifts_at_10_bar_and_drains_the_low_side():
    args = (1e5, 10e5, 2e5, 2.8e-6, CQ, 1e4, SMOOTHING.shuttle_band)
    assert flushing_flow(100e5, 95e5, *args)[0] == 0.0       # 5 bar apart: centred
    q = flushing_flow(100e5, 17e5, *args)[0]                  # shifted: low side to case
    assert q == pytest.approx(0.7 * 2.8e-6 * math.sqrt(2 * 16e5 / RHO), rel=0.01)


def test_bulk_modulus_pure_liquid_and_with_air():
    assert bulk_modulus(1e7, 1.5e9, 0.0, FLOOR)[0] == 1.5e9
    b = [bulk_modulus(p, 1.5e9, 0.002, FLOOR)[0] for p in (1e5, 1e6, 1e7, 3e7)]
    assert all(x < y for x, y in zip(b, b[1:])) and b[-1] < 1.5e9
    assert bulk_modulus(1e5, 1.5e9, 0.002, FLOOR)[0] < 1e8            # air dominates near 1 atm
    p, h = 2e6, 10.0
    fd = (bulk_modulus(p + h, 1.5e9, 0.002, FLOOR)[0]
          - bulk_modulus(p - h, 1.5e9, 0.002, FLOOR)[0]) / (2 * h)
    assert bulk_modulus(p, 1.5e9, 0.002, FLOOR)[1] == pytest.approx(fd, rel=1e-5)


def _arc_flow(theta, a_p=1.0, r=1.0, tan_a=math.tan(0.3), omega=1.0):
    """Kinematic delivery: -dV/dt summed over the chambers on the delivering arc."""
    q = 0.0
    for i in range(Z):
        th = theta + 2 * math.pi * i / Z
        dv = chamber_volume_rate(a_p, r, 0.0, tan_a, 1 + tan_a ** 2, 0.0, math.sin(th),
                                 math.cos(th), omega)
        if math.cos(th) < 0:
            q -= dv
    return q


def test_kinematic_flow_ripple_of_nine_pistons():
    """MODEL.md 6: peak-to-peak over mean (pi/2z) tan(pi/4z) = 1.527% at order 2z."""
    th = np.linspace(0, 2 * np.pi, 36000, endpoint=False)
    q = np.array([_arc_flow(t) for t in th])
    ripple = (q.max() - q.min()) / q.mean()
    assert ripple == pytest.approx(math.pi / (2 * Z) * math.tan(math.pi / (4 * Z)), rel=1e-3)
    assert ripple * 100 == pytest.approx(1.527, abs=0.001)
    spec = np.abs(np.fft.rfft(q - q.mean()))
    assert int(np.argmax(spec)) == 2 * Z
    # and the mean is the displacement law z A_p 2 R tan(alpha) n
    assert q.mean() == pytest.approx(Z * 2 * math.tan(0.3) / (2 * math.pi), rel=1e-6)


def _ideal_state(prm, theta_p, theta_m, p_hi, p_lo, lag=0.0):
    """Chambers at p_hi on the pressurised arcs (forward), switching ``lag`` after the
    dead centres; sides at the same pressures."""
    y = initial_state(prm, alpha=prm.pump_max_swash_angle)
    y[L.P1], y[L.P2] = p_hi, p_lo
    y[L.THP], y[L.THM] = theta_p, theta_m
    for i in range(Z):
        th = theta_p + 2 * math.pi * i / Z - lag
        y[L.PP0 + i] = p_hi if math.cos(th) < 0 else p_lo      # pump arc B -> side 1
        ph = theta_m + 2 * math.pi * i / Z
        y[L.PM0 + i] = p_hi if math.cos(ph) > 0 else p_lo      # motor arc A <- side 1
    return y


def _aux(prm, y):
    P = pack(prm)
    f = np.zeros(L.N_STATE)
    aux = np.zeros(L.N_AUX)
    C.evaluate(y, np.array([0.0, 0.0, 0.0, 0.0, 0.0]), P, f, np.zeros(L.N_CH),
               np.zeros((L.N_CH, 5)), np.zeros((L.N_CH, 3)),
               np.zeros((L.N_OTHER, L.N_OTHER)), False, aux)
    return aux


def test_motor_mean_torque_is_d_dp_over_2pi_and_ripples_kinematically():
    prm = Params.nominal()
    dp = 200e5
    ths = (np.arange(3600) + 0.5) * 2 * np.pi / 3600
    tq = np.array([_aux(prm, _ideal_state(prm, 0.0, t, prm.case_pressure + dp,
                                          prm.case_pressure))[L.A_TORQUE] for t in ths])
    assert tq.mean() == pytest.approx(prm.motor_displacement * dp / (2 * math.pi), rel=1e-3)
    ripple = (tq.max() - tq.min()) / tq.mean()
    assert ripple == pytest.approx(math.pi / (2 * Z) * math.tan(math.pi / (4 * Z)), rel=0.02)


def test_swivel_moment_zero_at_ideal_timing_and_proportional_to_lagged_dp():
    prm = Params.nominal()
    ths = (np.arange(1800) + 0.5) * 2 * np.pi / 1800     # no sample on a dead centre
    pc = prm.case_pressure
    a_p = math.pi * prm.pump_piston_diameter ** 2 / 4
    r = prm.pump_pitch_radius
    sec2 = 1 + math.tan(prm.pump_max_swash_angle) ** 2

    def mean_moment(dp, lag):
        # the inputs of _aux hold the pump still (omega_p = 0): pressure forces only
        return np.mean([_aux(prm, _ideal_state(prm, t, 0.0, pc + dp, pc, lag))[L.A_MSWASH]
                        for t in ths])

    scale = a_p * 200e5 * r
    assert abs(mean_moment(200e5, 0.0)) < 1e-3 * scale
    lag = 6 * math.pi / 180
    m1, m2 = mean_moment(100e5, lag), mean_moment(200e5, lag)
    assert m2 / m1 == pytest.approx(2.0, rel=1e-3)
    # continuous average: -A_p dp R z sin(lag) / pi sec^2(alpha); it destrokes (alpha > 0)
    assert m2 == pytest.approx(-a_p * 200e5 * r * Z * math.sin(lag) / math.pi * sec2, rel=0.01)


def _random_state(prm, rng):
    y = initial_state(prm)
    y[:L.N_CH] = rng.uniform(2e5, 3e7, L.N_CH)
    y[L.P1], y[L.P2] = rng.uniform(2e5, 3.3e7, 2)
    y[L.PC] = rng.uniform(1e5, 2e6)
    y[L.PS1], y[L.PS2] = rng.uniform(1e3, 2e6, 2)
    y[L.X] = rng.uniform(-0.026, 0.026)
    y[L.V] = rng.uniform(-0.2, 0.2)
    y[L.WM] = rng.uniform(-300, 300)
    y[L.ZM] = rng.uniform(-1e-3, 1e-3)
    y[L.WR] = y[L.WM] + rng.uniform(-5, 5)
    y[L.THM], y[L.THP] = rng.uniform(0, 2 * np.pi, 2)
    u = np.array([rng.uniform(0, 1.2), rng.uniform(0, 1.2), 20.0, 160.0, 10.0])
    return y, u


def test_analytic_jacobian_matches_finite_differences():
    prm = Params.nominal()
    P = pack(prm)
    rng = np.random.default_rng(7)
    for _ in range(25):
        y, u = _random_state(prm, rng)
        jac = C.dense_jacobian(y, u, P)
        for j in range(L.N_STATE):
            h = max(abs(y[j]) * 1e-7, 1.0 if j < L.N_PRESSURE else 1e-10)
            yp, ym = y.copy(), y.copy()
            yp[j] += h
            ym[j] -= h
            fd = (C.rhs(yp, u, P) - C.rhs(ym, u, P)) / (2 * h)
            for i in range(L.N_STATE):
                scale = np.max(np.abs(jac[i])) + 1e-30
                assert abs(fd[i] - jac[i, j]) <= 1e-4 * scale + 1e-4 * abs(fd[i]), \
                    (L.STATE_NAMES[i], L.STATE_NAMES[j], fd[i], jac[i, j])


def test_every_volume_balance_closes_on_the_boundary_flows():
    """Mass conservation of the assembly: the compression of all volumes equals what
    enters and leaves the circuit (internal flows cancel pairwise)."""
    prm = Params.nominal()
    P = pack(prm)
    rng = np.random.default_rng(3)
    for _ in range(50):
        y, u = _random_state(prm, rng)
        aux = np.zeros(L.N_AUX)
        C.evaluate(y, u, P, np.zeros(L.N_STATE), np.zeros(L.N_CH), np.zeros((L.N_CH, 5)),
                   np.zeros((L.N_CH, 3)), np.zeros((L.N_OTHER, L.N_OTHER)), False, aux)
        boundary = (aux[L.A_QCP] - aux[L.A_QCR] - aux[L.A_QLEAK] - aux[L.A_QF1]
                    - aux[L.A_QF2] - aux[L.A_QDRAIN] - aux[L.A_VRATE])
        scale = abs(aux[L.A_QCP]) + abs(aux[L.A_VRATE]) + abs(aux[L.A_QR1]) + 1e-6
        assert aux[L.A_COMP] == pytest.approx(boundary, abs=1e-9 * scale)


@pytest.mark.parametrize("factor", [0.5, 1.0, 2.0])
def test_a_port_at_the_dead_centre_is_shut_from_both_kidneys_whatever_the_edge_scale(factor):
    """Ideal timing (lap 0): the cylinder port leaves one notch exactly where it reaches the
    next, so at the dead centre it sees no area from either kidney. A blend of the edge
    that reaches outside the geometric opening would leave it bridging both, and a motor
    stalled there would leak the loop across by an amount set by the blend."""
    from highfid.valve_plate import kidney_area, kidney_half_span
    prm = Params.nominal()
    c = 0.5 * prm.cylinder_port_width
    h = kidney_half_span(c, prm.notch_length, 0.0)
    w = SMOOTHING.port_edge_rad * factor
    args = (prm.kidney_area, c, h, prm.notch_area, prm.notch_length, w)
    for psi in (math.pi / 2, -math.pi / 2):
        assert kidney_area(psi, *args) == (0.0, 0.0)
    # shut wherever the geometry is, never above the full area, exact away from the edges
    for psi in np.linspace(-math.pi / 2, math.pi / 2, 2001):
        d = abs(psi)
        exact = (prm.kidney_area * min(max((h + c - d) / (2 * c), 0.0), 1.0)
                 + prm.notch_area * min(max((h + prm.notch_length + c - d)
                                            / prm.notch_length, 0.0), 1.0))
        a, _ = kidney_area(psi, *args)
        assert a <= prm.kidney_area + prm.notch_area
        if exact == 0.0:
            assert a == 0.0
        edges = (h + c, h - c, h + c + prm.notch_length)
        if min(abs(d - e) for e in edges) > 2.5 * w:
            assert a == pytest.approx(exact, rel=1e-12, abs=1e-18)


def test_closing_blends_are_c1_and_exact_outside_their_band():
    from highfid.smooth import closing_clamp01, closing_ramp
    w = 0.1
    for f, exact in ((closing_ramp, lambda u: max(u, 0.0)),
                     (closing_clamp01, lambda u: min(max(u, 0.0), 1.0))):
        u = np.linspace(-0.5, 1.5, 4001)
        v = np.array([f(x, w)[0] for x in u])
        dv = np.array([f(x, w)[1] for x in u])
        assert np.all(v[u <= 0] == 0.0)
        far = (u >= 2 * w) & ((u <= 1 - 2 * w) | (u >= 1.0) | (f is closing_ramp))
        assert np.allclose(v[far], [exact(x) for x in u[far]], rtol=0, atol=1e-15)
        assert np.all(np.diff(v) >= -1e-15)                         # monotonic
        fd = np.gradient(v, u)
        assert np.allclose(fd[1:-1], dv[1:-1], atol=2e-2)           # slope is the derivative
        assert np.max(np.abs(np.diff(dv))) < 0.05                  # and continuous
