"""Issue 40, step 1 (the gate): the forward-neutral settled state by shooting Newton against
today's neutral phase; CPU ratios and neutral-pressure differences measured in one run.

Run: .venv/bin/python benchmarks/settled_newton.py [--designs 10] [--seed 7] [--rounds 3]
        [--method broyden|newton|chord|krylov] [--map-pitches 10] [--only nominal,bnd004]

Designs: the nominal one and ``--designs`` N designs on the faces of the default space
(``dataset.sample.boundary_points``, seed ``--seed``: ``benchmarks/ctq_speed.py
--boundary N``'s designs, labels bnd000...). For each, the forward-to-neutral run of the
label (the loaded phase with its ripple window, ``ctq.run_with_ripple_window``) is
integrated once to the end of the destroke (``meta['neutral_start']``, t2). From that
state, alternating ``--rounds`` times in this process, each timed by the process's CPU
(``time.process_time``, the median kept):

(a) today: ``ctq.settled_neutral(params, 1, ripple=True)`` with its run up to t2 taken
    from the cache: the 2 s of neutral settling, the doubled window (2 s at least, grown
    to 2.2 whole motor pitches of a slow creep), the guard and its moves, a stalled
    motor's two level runs (2 x 1.5 s), the signals' re-evaluation: all the label spends
    after t2. Its value is the label's (the Hann mean over whole pitches of the window).
(b) the prototype (``shooting_neutral``): the flywheel's hydrostatic braking integrated
    until |omega_m| < BRAKED_RAD_S, then PRE_NEWTON_S more; then a damped Newton
    iteration on the four slow states (the two lines, the servo position, the motor
    speed: SLOW; every other state forgets its start within a pump pitch and is
    integrated through) of the map from the state at the start of a pump pitch to the
    state MAP_PITCHES pump pitches (2 pi / (z omega_p) each) later, its shaft angles
    turned back after each evaluation (the pump's chambers renumbered: one pitch puts
    every piston where its neighbour was), its Jacobian by finite differences on the
    four slow states (four maps a column each); ``--method chord`` / ``broyden`` reuse
    or update it, ``krylov`` is ``scipy.optimize.newton_krylov`` (GMRES on directional
    derivatives of the same map). At the fixed point:

    * a motor that turns slower than STALL_RAD_S is stalled: the label's two levels
      (``highfid.stalled``) are two more fixed points, the motor turned to each level's
      angle, each the mean over one pump pitch (one pump revolution: identical pistons);
    * a creeping motor: the fixed point is the loop's equilibrium at that shaft angle.
      One motor pitch (pi / z) is integrated from it; its plain mean is the "1 pitch"
      value (the CTQ of a single whole pitch). The "verified" value adds the label's
      guard in the prototype's terms: a second pitch whose mean repeats the first's
      (``ctq.settled_pair``: 1 % or 0.05 psi) from a stable fixed point (every
      multiplier of the map inside the unit circle); the mean over both. Where the guard
      fails (a loop that hunts: its settled state is a limit cycle that does not repeat
      with the motor pitch, so it is no fixed point of any pitch map) the verified
      prototype falls back to today's path, its CPU added to the prototype's.

Prints per design today's value, the two prototype values and their differences [psi],
each one's CPU and CPU ratio today / prototype, the regime, the pump pitches integrated
(today's neutral phase against the prototype's braking, Newton and motor pitches), the
Newton iterations and the slowest multiplier of the map at the fixed point (its time
constant); then per variant the median and the smallest ratio and the gate: median
>= 1.5x with every |difference| <= 0.2 psi. A benchmark, not a test.

Measured (``--rounds 3``, the gate of issue 40 step 1: the defaults' 11 designs, seed 7;
ratios today / prototype, |diff| against today's value):

  method (Jacobian)                 "1 pitch" median / min   "verified" median / min
  newton (FD every iteration), run 1    2.34x / 1.47x           1.50x / 0.56x
  newton, run 2                         2.29x / 1.61x           1.56x / 0.57x
  broyden, no stability check           2.44x / 1.86x           1.78x / 0.67x (*)
  broyden + FD check (the default)      2.25x / 1.74x           1.54x / 0.62x
  the default, seed 11                  2.60x / 0.76x           1.87x / 0.63x

|diff| <= 0.120 psi ("1 pitch"), <= 0.021 psi ("verified"; seed 11: 0.048). (*) accepts
bnd004's unstable fixed point (two pitches that agree before the hunting has grown). On
seed 7, 5 of 11 designs stay below 1.5x verified: the three hunting designs (bnd001,
bnd002: consecutive pitch means from the fixed point differ by 0.1-0.4 psi; bnd004:
multiplier 1.015) fall back at 0.6-0.7x, and the 700 rpm designs, whose neutral phase
holds few pump pitches (840-1080 against 1373 at 1525 rpm), reach 1.4-1.5x. The "1
pitch" values on the hunting designs (0.06-0.12 psi off) are not the label's settled
state. Where the time goes (pump pitches, nominal design, newton): today 1373; the
prototype 286 braking and settling, 220 Newton (4 iterations of 5-6 ten-pitch maps),
430 for the two motor pitches.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import highfid  # noqa: E402
from highfid import ctq, layout as L, stalled  # noqa: E402
from highfid import integrator as I  # noqa: E402
from highfid import scenarios as S  # noqa: E402
from highfid.params import PSI, RPM, Z_PISTONS  # noqa: E402
from highfid.simulate import SimulationError, SolverSettings, extend  # noqa: E402

SLOW = np.array([L.P1, L.P2, L.X, L.WM])
"""The slow states the Newton iteration solves for: the two lines, the servo position
(the swash angle) and the motor speed. The others (chambers, charge node, servo chambers
and velocity, bristle, the dyno's washout) forget their start within a pump pitch
(measured: the finite-difference columns of the pitch map on them are -1 to 1e-3) and
are integrated through; the angles are the map's phase."""
SLOW_TOL = np.array([1000.0, 1000.0, 3e-7, 3e-3])
"""Convergence: every |full Newton step| or every |residual| of the map under this (SI;
1000 Pa = 0.15 psi on a line, 3e-7 m of servo stroke = 0.4 % of the neutral stroke,
3e-3 rad/s of creep). Tighter, the iteration stalls on the map's noise (the creeping
motor's pitch turns under it); the motor pitch integrated from the fixed point relaxes
what is left (measured: its mean within 0.02 psi of the label's on the steady designs)."""
FD_STEP = np.array([2e3, 2e3, 2e-7, 2e-3])
"""Finite-difference increments of the Jacobian's columns (above the integration's noise)."""
MAP_PITCHES = 10
"""Pump pitches of the map whose fixed point the Newton iteration solves for. Over one
pitch the slow multipliers are 0.97-0.99 (time constants 0.15-0.4 s against a 4 ms
pitch): G = Phi - I is near singular and the iteration found points 3 psi off the
settled value; over 5 pitches the 700 rpm designs needed 30-40 iterations; over 10,
3-9; over 20, about as many as over 10 at twice the cost."""
BRAKED_RAD_S = 2.0
"""The hydrostatic braking of the flywheel is integrated until |omega_m| is below this."""
BRAKE_CHUNK_S = 0.05
PRE_NEWTON_S = 0.4
"""... and then for this long [s] before the Newton iteration starts (measured on four
designs: 0.4 s halves the iterations of the 700 rpm designs, from 10-11 to 6-9)."""
STALL_RAD_S = ctq.STALLED_PITCH_FRACTION * ctq.MOTOR_PITCH_RAD / ctq.MAX_NEUTRAL_WINDOW_S
"""A fixed point whose motor turns slower than this is stalled (it would turn by less than
STALLED_PITCH_FRACTION of a pitch in the longest window)."""
HUNTING_CV = 0.1
"""Spread (standard deviation over mean) of |p1 - p2| over the pitch above which the loop
hunts (``benchmarks/neutral_regimes.py``)."""
MAX_NEWTON = 12
"""Newton iterations before the prototype settles 0.1 s more and restarts (MAX_RESTARTS)."""
KRYLOV_SCALE = 1e4
"""Residual scale of ``--method krylov`` (see ``newton_fixed_point``)."""
ROLL = 1
"""The pump's chambers after MAP_PITCHES pitches, renumbered by ROLL * MAP_PITCHES
(``np.roll``): measured, the rolled chambers of a stalled loop's fixed point repeat
within 1.3 Pa, the other direction misses by 1.8 bar."""
BACKTRACKS = 4
MAX_RESTARTS = 4
GRID_S = 2e-4
"""Output grid of the pitch integration (the neutral phase's, ``Scenario.coarse_dt``)."""


class Flow:
    """The compiled integrator on one design at neutral: pump pitches and longer spans
    from a state, counting the pump pitches integrated."""

    def __init__(self, prm, table, settings: SolverSettings, t_neutral: float):
        self.prm, self.table, self.s = prm, table, settings
        self.t_neutral = t_neutral
        """Start of the neutral phase: the inputs are constant from here on, and every
        span is integrated at times after it (relative times ``t0``, ``t_out``)."""
        self.P = settings.packed(prm)
        self.atol, self.lte_atol = settings.atol(), settings.lte_atol()
        self.pitch = 2.0 * math.pi / (Z_PISTONS * prm.pump_speed_rpm * RPM)
        self.pitches = 0.0

    def run(self, y0, t0, dur, t_out=None):
        """(state at t0 + dur, states at t_out); times relative to ``t_neutral``."""
        t_out = np.array([t0 + dur]) if t_out is None else t_out
        t_out = t_out + self.t_neutral
        t0 = t0 + self.t_neutral
        y_out = np.zeros((t_out.size, L.N_STATE))
        stats = np.zeros(I.N_STATS)
        y_fail = np.zeros(L.N_STATE)
        s = self.s
        I.integrate(np.asarray(y0, float), float(t0), float(t0 + dur), self.P, self.table,
                    t_out, s.dt, s.dt_min, s.step_angle, s.max_iter, self.atol, s.rtol,
                    self.lte_atol, s.lte_rtol, y_out, stats, y_fail)
        if int(stats[I.S_STATUS]) != I.STATUS_OK:
            raise SimulationError(f"prototype integration failed at t = {stats[I.S_T_FAIL]:.6f}")
        self.pitches += dur / self.pitch
        return y_out[-1].copy(), y_out

    def one_pitch(self, y):
        return self.run(y, 0.0, self.pitch)[0]


def newton_fixed_point(flow: Flow, y, method="newton", hold_speed=False):
    """Fixed point of the MAP_PITCHES-pump-pitch map on the slow states, from ``y``, by a
    damped Newton iteration (the step halved up to BACKTRACKS times while the scaled
    residual grows). Returns (state at the fixed point, iterations, converged, Jacobian
    of G = Phi - I or None). ``hold_speed``: the motor speed is not an unknown (a stalled
    level: omega_m = 0)."""
    idx = np.arange(SLOW.size)
    if hold_speed:
        idx = idx[SLOW[idx] != L.WM]
    cols, tol, h = SLOW[idx], SLOW_TOL[idx], FD_STEP[idx]

    def G(ybase, s):
        z = ybase.copy()
        z[cols] = s
        try:
            end = flow.run(z, 0.0, MAP_PITCHES * flow.pitch)[0]
        except SimulationError:                         # a wild iterate: an infinite residual
            return np.full(cols.size, np.inf), z
        return end[cols] - s, end

    if method == "krylov":
        # scipy's matrix-free Newton-Krylov on the same map, one base state (its phase
        # fixed): unknowns in units of FD_STEP, residual in units of tol / KRYLOV_SCALE, so
        # that the directional derivatives (step rdiff * max(1, |u|)) are one FD_STEP long
        # (sqrt(eps) would sit in the integration's noise); no line search (its derivative
        # is by a 1e-8 step)
        from scipy.optimize import newton_krylov
        from scipy.optimize import NoConvergence
        base = y.copy()
        s0 = base[cols].copy()
        calls = [0]

        def F(u):
            calls[0] += 1
            r = G(base, s0 + u * h)[0]
            return np.where(np.isfinite(r), r, 1e30) / (tol * KRYLOV_SCALE)
        try:
            u = newton_krylov(F, np.zeros(idx.size), f_tol=1.0 / KRYLOV_SCALE, rdiff=1.0,
                              method="gmres", inner_maxiter=idx.size + 1,
                              maxiter=MAX_NEWTON, line_search=None)
            ok = True
        except (NoConvergence, ValueError) as exc:
            u = exc.args[0] if isinstance(exc, NoConvergence) else np.zeros(idx.size)
            ok = False
        z = base.copy()
        z[cols] = s0 + u * h
        return z, calls[0], ok, None

    J, refresh = None, False
    phase = y.copy()
    s = y[cols].copy()
    r, end = G(y, s)
    for it in range(1, MAX_NEWTON + 1):
        if np.all(np.abs(r) <= tol):
            return _with(end, cols, s, phase), it - 1, True, J
        if J is None or method == "newton" or refresh:
            J = np.empty((idx.size, idx.size))
            for c in range(idx.size):
                sc = s.copy()
                sc[c] += h[c]
                J[:, c] = (G(y, sc)[0] - r) / h[c]
        step = np.linalg.solve(J, -r)
        norm = np.max(np.abs(r / tol))
        lam = 1.0
        for _ in range(BACKTRACKS + 1):
            s_try = s + lam * step
            y_try = _with(end, cols, s_try, phase)
            r_try, end_try = G(y_try, s_try)
            if np.max(np.abs(r_try / tol)) < norm:
                break
            lam *= 0.5
        if method == "broyden":
            ds, dr = s_try - s, r_try - r
            J += np.outer(dr - J @ ds, ds) / (ds @ ds)
        # chord and Broyden: the Jacobian refreshed where its full step was refused
        refresh = lam < 1.0
        s, y, r, end = s_try, y_try, r_try, end_try
        if lam == 1.0 and np.all(np.abs(step) <= tol):
            return _with(end, cols, s, phase), it, True, J
    return y, MAX_NEWTON, False, J


def map_jacobian(flow: Flow, y):
    """dG/ds of the map on the slow states at ``y`` by finite differences (five maps):
    the stability check of a fixed point found with a secant or a stale Jacobian."""
    dur = MAP_PITCHES * flow.pitch
    r0 = flow.run(y, 0.0, dur)[0][SLOW] - y[SLOW]
    J = np.empty((SLOW.size, SLOW.size))
    for c in range(SLOW.size):
        z = y.copy()
        z[SLOW[c]] += FD_STEP[c]
        J[:, c] = (flow.run(z, 0.0, dur)[0][SLOW] - z[SLOW] - r0) / FD_STEP[c]
    return J


def _with(y, cols, s, phase=None):
    """``y`` with the slow states ``s``; with ``phase`` (a state), turned back to its
    shaft angles: the pump's chambers renumbered by the MAP_PITCHES pitches its shaft
    has turned (chamber i sits at theta_p + 2 pi i / z, and the pistons are identical),
    the motor's angle set back (its chambers follow within the pitch)."""
    z = y.copy()
    if phase is not None:
        z[L.PP0:L.PP0 + L.Z] = np.roll(y[L.PP0:L.PP0 + L.Z], ROLL * MAP_PITCHES)
        z[L.THP] = phase[L.THP]
        z[L.THM] = phase[L.THM]
    z[cols] = s
    return z


def multipliers(J):
    """Eigenvalues of the pitch map's Jacobian (I + dG/ds), by modulus."""
    mu = np.linalg.eigvals(np.eye(J.shape[0]) + J)
    return mu[np.argsort(-np.abs(mu))]


def pitch_mean(flow: Flow, y, dur, t0=0.0):
    """Mean |p1 - p2| [psi] over ``dur`` [s] from ``y`` (grid GRID_S) and the states."""
    n = max(int(round(dur / GRID_S)), 4)
    t = t0 + np.linspace(0.0, dur, n + 1)
    end, Y = flow.run(y, t0, dur, t)
    dp = np.abs(Y[:, L.P1] - Y[:, L.P2])
    return float(np.trapezoid(dp, t) / dur) / PSI, t, Y


def motor_pitch_mean(flow: Flow, y):
    """Plain mean |p1 - p2| [psi] over one motor pitch (pi / z of shaft angle) from ``y``,
    its spread (std / mean), its duration [s] and the state at its end."""
    w = abs(y[L.WM])
    dur = min(1.05 * ctq.MOTOR_PITCH_RAD / max(w, 1e-3), ctq.MAX_NEUTRAL_WINDOW_S)
    n = max(int(round(dur / GRID_S)), 50)
    t = np.linspace(0.0, dur, n + 1)
    _, Y = flow.run(y, 0.0, dur, t)
    th = Y[:, L.THM]
    while abs(th[-1] - th[0]) < ctq.MOTOR_PITCH_RAD:
        if t[-1] > ctq.MAX_NEUTRAL_WINDOW_S:
            raise ctq.CreepTooSlowError("less than a pitch in the longest window", math.inf)
        more = 0.5 * dur
        t2 = t[-1] + np.linspace(0.0, more, int(round(more / GRID_S)) + 1)[1:]
        _, Y2 = flow.run(Y[-1], t[-1], more, t2)
        t, Y = np.concatenate([t, t2]), np.concatenate([Y, Y2])
        th = Y[:, L.THM]
    target = th[0] + math.copysign(ctq.MOTOR_PITCH_RAD, th[-1] - th[0])
    d = th - target
    k = int(np.flatnonzero(np.sign(d[:-1]) != np.sign(d[1:]))[0])
    t_b = t[k] + (t[k + 1] - t[k]) * d[k] / (d[k] - d[k + 1])
    m = t <= t_b
    dp = np.abs(Y[m, L.P1] - Y[m, L.P2])
    tt = np.append(t[m], t_b)
    dp = np.append(dp, np.interp(t_b, t, np.abs(Y[:, L.P1] - Y[:, L.P2])))
    mean = float(np.trapezoid(dp, tt) / t_b)
    sd = float(np.sqrt(np.trapezoid((dp - mean) ** 2, tt) / t_b))
    w = (t_b - t[k]) / (t[k + 1] - t[k])
    return mean / PSI, sd / mean, t_b, (1.0 - w) * Y[k] + w * Y[k + 1]


def shooting_neutral(prm, y2, t2, table, settings, method="newton"):
    """The prototype: the forward-neutral pressure [psi] from the state ``y2`` at the end
    of the destroke. Returns (value of the first pitch, verified value, info); a value is
    None where the prototype falls back to today's path. ``info['cpu_first']``: the CPU
    [s] spent up to the first value."""
    c0 = time.process_time()
    flow = Flow(prm, table, settings, t2)
    info = dict(newton_its=0, restarts=0)
    y, t = y2.copy(), 0.0
    while abs(y[L.WM]) > BRAKED_RAD_S:                 # the hydrostatic braking
        y, _ = flow.run(y, t, BRAKE_CHUNK_S)
        t += BRAKE_CHUNK_S
    y, _ = flow.run(y, t, PRE_NEWTON_S)
    t += PRE_NEWTON_S
    info["braked_s"] = t

    def done(first, verified, regime):
        info.update(regime=regime, pitches=flow.pitches)
        info.setdefault("cpu_first", time.process_time() - c0)
        info.setdefault("pitches_first", flow.pitches)
        return first, verified, info

    for restart in range(MAX_RESTARTS + 1):
        yf, its, ok, J = newton_fixed_point(flow, y, method)
        info["newton_its"] += max(its, 0)
        if ok:
            break
        info["restarts"] += 1
        y, _ = flow.run(y, t, 0.1)                       # settle a little more and retry
        t += 0.1
    info["pitches_to_fp"] = flow.pitches
    if not ok:
        return done(None, None, "no fixed point")
    if method != "newton" or J is None:                 # a secant or stale J says nothing
        J = map_jacobian(flow, yf)
    mu = multipliers(J)
    info["mu"] = float(abs(mu[0]))
    info["tau_s"] = -MAP_PITCHES * flow.pitch / math.log(abs(mu[0])) \
        if abs(mu[0]) < 1 else math.inf
    dur = MAP_PITCHES * flow.pitch
    creep = abs(flow.run(yf, 0.0, dur)[0][L.THM] - yf[L.THM]) / dur
    info["creep_rad_s"] = creep
    if creep < STALL_RAD_S:
        levels = []
        for angle in stalled.level_angles(float(yf[L.THM]), prm.motor_plate_index):
            z = yf.copy()
            z[L.THM], z[L.WM] = angle, 0.0
            zf, its, ok, _ = newton_fixed_point(flow, z, method, hold_speed=True)
            info["newton_its"] += max(its, 0)
            if not ok or abs(zf[L.WM]) >= STALL_RAD_S:
                return done(None, None, "stalled, breaks away at a level")
            levels.append(pitch_mean(flow, zf, flow.pitch)[0])
        info["levels"] = tuple(levels)
        # a stalled level is a fixed point of the pump-pitch map itself: nothing to verify
        v = 0.5 * (levels[0] + levels[1])
        return done(v, v, "stalled")
    if ctq.MOTOR_PITCH_RAD / creep > ctq.MAX_NEUTRAL_WINDOW_S:
        return done(None, None, "creeps too slowly")
    v1, spread, d1, y1 = motor_pitch_mean(flow, yf)
    info.update(spread=spread, motor_pitch_s=d1)
    if spread > HUNTING_CV:
        return done(None, None, "hunting")
    info["cpu_first"] = time.process_time() - c0
    info["pitches_first"] = flow.pitches
    # the verification: a second pitch, whose mean must repeat the first's (the label's
    # guard, ``ctq.settled_pair``), from a stable fixed point
    v2, spread2, d2, _ = motor_pitch_mean(flow, y1)
    info["second_pitch_psi"] = v2
    v = (v1 * d1 + v2 * d2) / (d1 + d2)
    if info.get("mu", 0.0) >= 1.0:
        return done(v1, None, "creeping, unstable fixed point (hunts)")
    if spread2 > HUNTING_CV or not ctq.settled_pair(v1, v2, ctq.NEUTRAL_SETTLE_ABS_PSI):
        return done(v1, None, "creeping, pitches differ")
    return done(v1, v, "creeping")


# --- today's neutral phase from the cached state at t2 -----------------------------------
def label_run_to_t2(prm, settings):
    """The forward-to-neutral run of the label (``ctq.run_with_ripple_window``: the loaded
    phase with its ripple window), integrated to the end of the destroke."""
    f = settings.phases()
    sc = S.to_neutral(prm, 1, f.neutral_window_s, f.ripple_loaded_s, f)
    t2 = sc.meta["neutral_start"]
    res = ctq.run_with_ripple_window(prm, dataclasses.replace(sc, t_end=sc.meta["loaded_end"]),
                                     settings)
    return extend(res, dataclasses.replace(sc, t_end=t2), settings), sc


def today_neutral(prm, res_t2, settings):
    """``ctq.settled_neutral(prm, 1, ripple=True)`` with its run up to t2 taken from
    ``res_t2``: (value, info)."""
    real = ctq.run_to_neutral

    def cached(params, scenario, s=None, ripple=False):
        return ctq.extend_to_neutral(res_t2, scenario, s)
    ctq.run_to_neutral = cached
    try:
        info = {}
        v, ok, res = ctq.settled_neutral(prm, 1, settings, strict=False, ripple=True,
                                         info=info)
    finally:
        ctq.run_to_neutral = real
    a, b = res.scenario.meta["neutral_window"]
    t2 = res_t2.scenario.t_end
    pitch = 2.0 * math.pi / (Z_PISTONS * prm.pump_speed_rpm * RPM)
    sim = res.scenario.t_end - t2
    if info.get("method") == ctq.STALLED_METHOD:
        sim += 2 * (stalled.STALLED_SETTLE_S + 2 * stalled.STALLED_WINDOW_S)
    return v, dict(settled=ok, method=info.get("method"), window_s=b - a,
                   pitches=sim / pitch)


def items(n: int, seed: int):
    from ctq_speed import boundary_items
    return [("nominal", highfid.Params.nominal())] + (boundary_items(n, seed) if n else [])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=10,
                    help="designs on the faces of the space besides the nominal one")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--method", default="broyden",
                    choices=("newton", "chord", "broyden", "krylov"),
                    help="newton: finite-difference Jacobian every iteration; chord / "
                    "broyden: reused / updated (refreshed where a full step is refused), "
                    "the stability check's Jacobian taken at the fixed point; krylov: "
                    "scipy newton_krylov (its 'iterations' are map evaluations)")
    ap.add_argument("--map-pitches", type=int, default=MAP_PITCHES,
                    help="pump pitches of the map whose fixed point Newton solves for")
    ap.add_argument("--rounds", type=int, default=1,
                    help="timed alternations of (a) and (b) per design (median kept)")
    ap.add_argument("--only", help="comma-separated design labels")
    args = ap.parse_args()
    globals()["MAP_PITCHES"] = args.map_pitches
    settings = SolverSettings()
    designs = items(args.designs, args.seed)
    if args.only:
        designs = [d for d in designs if d[0] in args.only.split(",")]
    print(f"forward neutral, {len(designs)} designs, method {args.method}, map of "
          f"{MAP_PITCHES} pump pitches; CPU ratios today / prototype measured in this run "
          f"(median of {args.rounds} alternation(s))")
    print("  'verified': the prototype with its guard (a second motor pitch must repeat the "
          "first, a stable fixed point), today's path where the guard fails")
    print("  '1 pitch': the value of the first motor pitch from the fixed point, unguarded")
    rows = []
    for label, prm in designs:
        res_t2, sc = label_run_to_t2(prm, settings)
        y2, t2 = res_t2.states[-1], res_t2.scenario.t_end
        table = sc.inputs.table()
        if not rows:                                    # compile outside the timing
            today_neutral(prm, res_t2, settings)
            shooting_neutral(prm, y2, t2, table, settings, args.method)
        ca, cv, c1 = [], [], []
        for _ in range(args.rounds):
            c0 = time.process_time()
            va, ia = today_neutral(prm, res_t2, settings)
            ca.append(time.process_time() - c0)
            c0 = time.process_time()
            v1, vv, ib = shooting_neutral(prm, y2, t2, table, settings, args.method)
            cpu = time.process_time() - c0
            fallback = 0.0
            if vv is None or v1 is None:                # today's path, timed
                c0 = time.process_time()
                today_neutral(prm, res_t2, settings)
                fallback = time.process_time() - c0
            cv.append(cpu + (fallback if vv is None else 0.0))
            c1.append(ib["cpu_first"] + (fallback if v1 is None else 0.0))
        v1 = va if v1 is None else v1
        vv = va if vv is None else vv
        row = dict(label=label, rpm=prm.pump_speed_rpm, va=va, v1=v1, vv=vv,
                   r1=statistics.median(ca) / statistics.median(c1),
                   rv=statistics.median(ca) / statistics.median(cv), today=ia, proto=ib)
        rows.append(row)
        print(f"{label:8s} {prm.pump_speed_rpm:5.0f} rpm  today {va:7.3f} psi, CPU "
              f"{statistics.median(ca):5.2f} s | 1 pitch: {v1:7.3f} psi, diff {v1 - va:+6.3f}, "
              f"CPU {statistics.median(c1):5.2f} s, ratio {row['r1']:4.2f} | verified: "
              f"{vv:7.3f} psi, diff {vv - va:+6.3f}, CPU {statistics.median(cv):5.2f} s, "
              f"ratio {row['rv']:4.2f} | {ib.get('regime', '?')}", flush=True)
        print(f"         pump pitches integrated: today {ia['pitches']:5.0f} (window "
              f"{ia['window_s']:.2f} s), prototype {ib['pitches_first']:5.0f} to the first "
              f"value, {ib['pitches']:5.0f} verified (braking + settling {ib['braked_s']:.2f} "
              f"s, {ib.get('pitches_to_fp', 0):4.0f} to the fixed point, Newton iterations "
              f"{ib['newton_its']}, restarts {ib['restarts']}); slowest multiplier of the "
              f"{MAP_PITCHES}-pitch map {ib.get('mu', math.nan):.3f} (tau "
              f"{ib.get('tau_s', math.nan):.2f} s); second pitch "
              f"{ib.get('second_pitch_psi', math.nan):.3f} psi", flush=True)
    print()
    gates = []
    for key, d, name in (("r1", "v1", "1 pitch, unguarded"), ("rv", "vv", "verified")):
        ratios = [r[key] for r in rows]
        worst = max(abs(r[d] - r["va"]) for r in rows)
        med = statistics.median(ratios)
        gate = med >= 1.5 and worst <= 0.2
        gates.append(gate)
        print(f"{name:20s}: CPU today / prototype median {med:.2f}x, min {min(ratios):.2f}x "
              f"({sum(x < 1.5 for x in ratios)} of {len(rows)} designs below 1.5x); largest "
              f"|diff| {worst:.3f} psi -> gate (median >= 1.5x, every |diff| <= 0.2 psi) "
              f"{'passes' if gate else 'FAILS'}")


if __name__ == "__main__":
    main()
