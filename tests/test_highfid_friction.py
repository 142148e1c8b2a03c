"""The bristle friction law (highfid/friction.py) on a single body, with the motor's
friction parameters and smoothing scale: stiction holds below breakaway, gives way at
breakaway whatever the loading rate, and does not creep under a vibrating load."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from scipy.optimize import brentq

from highfid import Params
from highfid.friction import bristle_friction, stribeck_level
from highfid.smooth import SMOOTHING


@pytest.fixture(scope="module")
def motor():
    return Params.nominal()


def _friction_args(prm, smoothing=SMOOTHING):
    return (prm.motor_coulomb_torque, prm.motor_breakaway_torque, prm.motor_stribeck_speed,
            prm.motor_bristle_stiffness, prm.motor_bristle_damping,
            prm.motor_viscous_friction, smoothing.motor_speed_rad_s, smoothing.bristle_onset)


def _run(prm, torque, t_end, max_step=np.inf):
    """Shaft of inertia J under ``torque(t)`` [N m] against its friction, from rest."""
    args = _friction_args(prm)

    J = prm.motor_inertia

    def f(t, y):
        w, z, _ = y
        zr, _, _, tf, _, _ = bristle_friction(w, z, *args)
        return [(torque(t) - tf) / J, zr, w]

    def jac(t, y):     # the law's own derivatives (the ones the simulator uses)
        _, dzr_dw, dzr_dz, _, dtf_dw, dtf_dz = bristle_friction(y[0], y[1], *args)
        return [[-dtf_dw / J, -dtf_dz / J, 0.0], [dzr_dw, dzr_dz, 0.0], [1.0, 0.0, 0.0]]

    return solve_ivp(f, (0.0, t_end), [0.0, 0.0, 0.0], method="Radau", jac=jac, rtol=1e-8,
                     atol=[1e-9, 1e-12, 1e-12], max_step=max_step, dense_output=True)


@pytest.mark.parametrize("rate_nm_per_s", [2.0, 0.2, 0.02])
def test_breakaway_torque_does_not_depend_on_the_loading_rate(motor, rate_nm_per_s):
    """A torque ramped up from zero to 1.3 F_s: the friction torque peaks at the
    breakaway torque F_s (Dupont et al. 2002: the stuck force is capped at F_s) and the
    shaft ends up sliding, for loading rates two decades apart. A law that switches its
    cap off at small velocities lets a slowly loaded shaft hold far more."""
    t_s = motor.motor_breakaway_torque
    t_ramp = 1.3 * t_s / rate_nm_per_s
    t_end = t_ramp + 1.0
    sol = _run(motor, lambda t: rate_nm_per_s * min(t, t_ramp), t_end, max_step=t_ramp / 400)
    t = np.linspace(0.0, t_end, 20001)
    w, z, _ = sol.sol(t)
    friction = np.array([bristle_friction(wi, zi, *_friction_args(motor))[3]
                         for wi, zi in zip(w, z)])
    # before the shaft slides (below the Stribeck speed; the viscous part grows after)
    sticking = w < motor.motor_stribeck_speed
    assert friction[sticking].max() == pytest.approx(t_s, rel=0.03)
    assert w[-1] > motor.motor_stribeck_speed


def test_a_load_below_breakaway_is_held_without_creep(motor):
    """90 % of the breakaway torque, held for 20 s: the shaft turns by no more than the
    elastic presliding deflection T / sigma0 (stiction, not slow sliding)."""
    tq = 0.9 * motor.motor_breakaway_torque
    sol = _run(motor, lambda t: tq * min(t / 0.5, 1.0), 20.0, max_step=0.05)
    theta = sol.y[2]
    presliding = motor.motor_breakaway_torque / motor.motor_bristle_stiffness
    assert np.abs(theta).max() < 1.5 * presliding
    assert abs(theta[-1] - sol.sol(10.0)[2]) < 0.01 * presliding


def test_a_vibrating_load_below_the_elastic_limit_does_not_walk(motor):
    """Mean 40 %, amplitude 20 % of breakaway at 30 Hz (a piston-ripple-like load), 5 s:
    purely elastic presliding, so the shaft angle oscillates about a fixed mean (plain
    LuGre walks here: the reason for the elasto-plastic law)."""
    t_s = motor.motor_breakaway_torque
    sol = _run(motor, lambda t: t_s * (0.4 + 0.2 * np.sin(2 * np.pi * 30.0 * t))
               * min(t / 0.2, 1.0), 5.0, max_step=2e-3)
    t = np.linspace(1.0, 5.0, 4001)
    theta = sol.sol(t)[2]
    presliding = t_s / motor.motor_bristle_stiffness
    first, last = theta[t < 1.5].mean(), theta[t > 4.5].mean()
    assert abs(last - first) < 0.01 * presliding


@pytest.mark.parametrize("factor", [0.5, 1.0, 2.0])
@pytest.mark.parametrize("speed", [0.05, 0.3, 1.0, 5.0])
def test_steady_sliding_friction_is_the_stribeck_curve_whatever_the_smoothing(motor, speed,
                                                                            factor):
    """Sliding at a constant speed, the bristle settles (dz/dt = 0) where the friction is
    exactly g(v) + b v, the Stribeck curve: the blends of |v|, sign(v) and of the plastic
    onset must not shift the level a creeping motor holds at neutral (MODEL.md 6: no CTQ
    may move with a smoothing scale). What remains is the |v| blend, eps / v (4e-5 at
    0.05 rad/s); a plastic onset blended across full sliding lowered it by about 0.4 of
    its width (2 %)."""
    args = _friction_args(motor, SMOOTHING.scaled(factor))
    g, _ = stribeck_level(speed, *args[:3])
    z_ss = brentq(lambda z: bristle_friction(speed, z, *args)[0], 0.0, 2.0 * g / args[3],
                  xtol=1e-16, rtol=1e-14)
    force = bristle_friction(speed, z_ss, *args)[3]
    assert force == pytest.approx(g + motor.motor_viscous_friction * speed, rel=1e-4)
