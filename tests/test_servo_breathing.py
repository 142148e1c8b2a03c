"""The servo's breathing at full stroke (``surrogate.servo_breathing``): its limits."""
import math

import numpy as np
import pytest

from surrogate.servo_breathing import breathing_flow, edge_conductance, swivel_moment_wave

Z = 9
M = 80                      # samples per pitch
W_PITCH = Z * 1800 * 2 * math.pi / 60


def sine_moment(amplitude, harmonic=1):
    k = np.arange(M)
    return 100.0 + amplitude * np.cos(2 * math.pi * harmonic * k / M)


def flow_of(moment, **changes):
    f = dict(arm=0.1, a_s=5e-4, k_net=5e7, mass=2.0, damping=2e3, kq=1e-7, dp_t=1e4,
             c_fed=1e-13, c_drained=3e-14)
    f.update(changes)
    out = np.empty(M)
    breathing_flow(moment, W_PITCH, f["arm"], f["a_s"], f["k_net"], f["mass"], f["damping"],
                   f["kq"], f["dp_t"], f["c_fed"], f["c_drained"], out)
    return out


def test_quasi_static_piston_moves_with_the_moment_and_the_chamber_draws_its_volume():
    """Without mass, damping and chamber compliance (an open edge, a stiff oil) the
    piston follows F / K and the fed chamber draws a_s dx/dt from the charge node:
    for M = M0 + m cos(phi) the flow is -a_s m w sin(phi) / (arm K)."""
    a_s, arm, k, amp = 5e-4, 0.1, 5e7, 20.0
    got = flow_of(sine_moment(amp), mass=0.0, damping=0.0, kq=1e-1, c_fed=1e-20,
                  c_drained=1e-20)
    phi = 2 * math.pi * np.arange(M) / M
    want = -a_s * amp * W_PITCH * np.sin(phi) / (arm * k)
    assert got == pytest.approx(want, rel=1e-6, abs=1e-6 * np.abs(want).max())


def test_steady_moment_draws_nothing_and_a_stiffer_stop_draws_less():
    soft = np.ptp(flow_of(sine_moment(20.0, 3)))
    assert np.abs(flow_of(np.full(M, 120.0))).max() < 1e-12 * soft     # rounding only
    stiff = np.ptp(flow_of(sine_moment(20.0, 3), k_net=1e9))
    assert 0.0 < stiff < soft / 5


def test_swivel_moment_of_equal_chambers_is_the_pivot_offsets_alone():
    """Every chamber at one pressure p: the pistons' arms R sin(theta) cancel over the
    ring and the moment is z A (p - p_case) (-e) sec^2(alpha) at every angle (eq 14)."""
    n = Z * M
    area, r, e, tan_a, p, p_case = 2e-4, 0.035, 1e-3, 0.3, 2e7, 2e5
    out = np.empty(M)
    swivel_moment_wave(np.full(n, p), 0.03, area, r, e, tan_a, p_case, Z, np.empty(n), out)
    assert out == pytest.approx(Z * area * (p - p_case) * -e * (1 + tan_a ** 2), rel=1e-9)


def test_edge_conductance_is_laminar_below_its_transition_and_the_root_laws_above():
    """A swing well below dp_t sees the orifice law's laminar slope kq / sqrt(dp_t); one
    well above it sees the first harmonic of kq sqrt(dp): fitted to the law's own flow
    over a sine of that swing (eq 3, ``highfid.orifice.orifice_flow``)."""
    from highfid.orifice import orifice_flow
    kq, dp_t = 1e-7, 1e4
    assert edge_conductance(kq, dp_t, 1.0) == pytest.approx(kq / math.sqrt(dp_t), rel=1e-6)
    swing = 1e3 * dp_t
    phi = np.linspace(0, 2 * math.pi, 4001)[:-1]
    q = np.array([orifice_flow(1.0, swing * math.sin(f), kq, dp_t)[0] for f in phi])
    fundamental = 2 * np.mean(q * np.sin(phi)) / swing
    assert edge_conductance(kq, dp_t, swing) == pytest.approx(fundamental, rel=2e-3)
