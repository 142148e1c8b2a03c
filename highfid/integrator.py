"""Stiff implicit integrator: variable-step BDF2 with full Newton, compiled with numba.

The chambers are microsecond-stiff (orifice conductance over a few cm^3 of oil), so an
explicit method would need steps below 1e-7 s (MODEL.md 7). BDF2 is A-stable; its
variable-step form (ratio w = h_n / h_{n-1}, Hairer-Wanner II, III.5) is

    y_{n+1} - (1+w)^2/(1+2w) y_n + w^2/(1+2w) y_{n-1} = h (1+w)/(1+2w) f(y_{n+1}).

Each step is solved by Newton's method with the analytic Jacobian, which is refreshed
at every iteration (the orifice law is too nonlinear for a frozen one, MODEL.md 7).
The linear system is solved by block elimination: the 18 chamber equations have a
diagonal block, so a Schur complement reduces every solve to a dense 10 x 10 system (the 12 other
states less the two shaft angles, which the BDF relation eliminates)
(``circuit`` module docstring). A step whose Newton iteration has not converged within
``max_iter`` is never accepted: it is retried with a quarter of the step, and below
``h_min`` the run stops with an error status that ``simulate`` turns into an exception.
"""
import numpy as np
from numba import njit

from ._jit import JIT

from .circuit import evaluate, workspace
from .layout import (N_CH, N_INPUT, N_OTHER, N_PRESSURE, N_STATE, P1, P2, PC, PM0, PS1,
                     PS2, THM, THP, U_WP, V, WM, WR, X, ZM)
from .pack import K

STATUS_OK = 0
STATUS_NEWTON_FAILED = 1
STATUS_NONFINITE = 2

P_MIN = -1.0e5
"""Bound [Pa] on Newton iterates of pressures. The fluid law (``fluid``) keeps exact
solutions positive (B_eff -> 0 as p -> 0), so this only stops a wild iterate; a
component held at the bound does not count against convergence."""

P_UNDERSHOOT = 1.0
"""A step that leaves an absolute pressure below -P_UNDERSHOOT [Pa] has overshot (exact
solutions stay positive) and is retried smaller; above it, a negative value is round-off
of a volume cavitated to vacuum and is set to zero. Pure liquid (air_fraction = 0) has
no cavitation model: its pressures may go negative and are left alone."""

UNDERSHOOT_FRACTION = 0.2
"""A chamber pressure below this fraction of min(its last value, the sides) is taken as an
overshoot while the step is longer than UNDERSHOOT_MIN_STEP_S; shorter steps are
trusted (a genuinely cavitating chamber is then resolved, not refused)."""
UNDERSHOOT_MIN_STEP_S = 5e-5 / 16.0
"""Steps [s] up to which such a pressure is trusted (a sixteenth of the 5e-5 s step
limit the check was written for)."""


@njit(**JIT)
def step_limit(h_max, step_angle, omega_p, omega_m):
    """Largest step [s]: ``h_max``, and the time the faster shaft takes to turn through
    ``step_angle`` [rad] (the valve-plate timing: the port transitions, the fastest
    events of the model, pass at the shaft speed). ``step_angle`` <= 0: h_max.

    Parameters
    ----------
    h_max : float
        The largest step [s].
    step_angle : float
        Shaft angle per step [rad]; <= 0 turns the limit off.
    omega_p, omega_m : float
        Pump and motor shaft speeds [rad/s].

    Returns
    -------
    float
        The step limit [s].
    """
    w = max(abs(omega_p), abs(omega_m))
    if step_angle <= 0.0 or w <= 0.0:
        return h_max
    return min(h_max, step_angle / w)


# stats layout
S_STEPS, S_ITERS, S_MAX_ITERS, S_REJECTED, S_STATUS, S_T_FAIL, S_LTE_REJECTED = range(7)
N_STATS = 7


@njit(**JIT)
def inputs_at(prof, t, u):
    """Interpolate the input profiles (row 0 times, rows 1.. values) at time t, held
    constant outside (``np.interp``'s rule). The profiles have a handful of points: a
    linear search costs a tenth of ``np.interp``'s checks, once per step.

    Parameters
    ----------
    prof : numpy.ndarray
        The profile table (``Inputs.table``): row 0 times [s], rows 1.. the inputs.
    t : float
        The time [s].
    u : numpy.ndarray
        Out: the inputs at ``t``.

    Returns
    -------
    None
        The inputs go to ``u``.
    """
    times = prof[0]
    m = times.size
    if t <= times[0]:
        for j in range(N_INPUT):
            u[j] = prof[j + 1, 0]
        return
    if t >= times[m - 1]:
        for j in range(N_INPUT):
            u[j] = prof[j + 1, m - 1]
        return
    k = 1
    while times[k] < t:
        k += 1
    span = times[k] - times[k - 1]
    w = (t - times[k - 1]) / span if span > 0.0 else 1.0
    for j in range(N_INPUT):
        u[j] = prof[j + 1, k - 1] + w * (prof[j + 1, k] - prof[j + 1, k - 1])


@njit(**JIT)
def solve_dense(a, b):
    """Solve a x = b in place (Gaussian elimination, partial pivoting); returns x in b.

    Parameters
    ----------
    a : numpy.ndarray
        The (n, n) matrix, overwritten.
    b : numpy.ndarray
        The right-hand side (n,), overwritten with the solution.

    Returns
    -------
    None
        The solution is in ``b``.
    """
    n = b.size
    for col in range(n):
        piv = col
        big = abs(a[col, col])
        for r in range(col + 1, n):
            if abs(a[r, col]) > big:
                big = abs(a[r, col])
                piv = r
        if piv != col:
            for c in range(n):
                tmp = a[col, c]
                a[col, c] = a[piv, c]
                a[piv, c] = tmp
            tmp = b[col]
            b[col] = b[piv]
            b[piv] = tmp
        d = a[col, col]
        for r in range(col + 1, n):
            m = a[r, col] / d
            if m != 0.0:
                for c in range(col + 1, n):
                    a[r, c] -= m * a[col, c]
                b[r] -= m * b[col]
    for r in range(n - 1, -1, -1):
        s = b[r]
        for c in range(r + 1, n):
            s -= a[r, c] * b[c]
        b[r] = s / a[r, r]


# Newton unknowns of the "other" block: the shaft angles are eliminated (theta_p is
# fixed by the speed profile, theta_m = psi + gamma * omega_m is linear in omega_m).
_RED = np.array([P1, P2, PC, PS1, PS2, X, V, WM, ZM, WR]) - N_CH
N_RED = _RED.size
_R_P1, _R_P2, _R_X, _R_V, _R_WM = 0, 1, 5, 6, 7
_O_THM = THM - N_CH
_PUMP_RC = np.array([_R_P1, _R_P2, _R_X, _R_V])       # reduced columns of bk[:, (0, 1, 3, 4)]
_PUMP_BK = np.array([0, 1, 3, 4])


@njit(**JIT)
def newton_solve(gamma, res, dg, bk, ck, e, dy, s_mat, ro):
    """Solve (I - gamma J) dy = -res for the chamber block and the reduced other block.

    The angle rows must have zero residual (the caller sets theta_p and theta_m from
    the BDF relation), so d theta_p = 0 and d theta_m = gamma * d omega_m. The diagonal
    chamber block is eliminated by its Schur complement, leaving a dense 10 x 10 solve.

    Parameters
    ----------
    gamma : float
        The BDF2 coefficient times the step [s].
    res : numpy.ndarray
        The Newton residual.
    dg, bk, ck, e : numpy.ndarray
        The Jacobian blocks of ``circuit.evaluate``.
    dy : numpy.ndarray
        Out: the Newton correction.
    s_mat, ro : numpy.ndarray
        Scratch of the reduced 10 x 10 system.

    Returns
    -------
    None
        The correction is in ``dy``.
    """
    for r in range(N_RED):
        orr = _RED[r]
        for c in range(N_RED):
            s_mat[r, c] = -gamma * e[orr, _RED[c]]
        s_mat[r, _R_WM] -= gamma * gamma * e[orr, _O_THM]
        s_mat[r, r] += 1.0
        ro[r] = -res[N_CH + orr]
    for k in range(N_CH):
        inv = 1.0 / (1.0 - gamma * dg[k])
        rc = -res[k] * inv
        c0 = -gamma * ck[k, 0]
        c1 = -gamma * ck[k, 1]
        c2 = -gamma * ck[k, 2]
        gi = gamma * inv
        g0 = gi * bk[k, 0]
        g1 = gi * bk[k, 1]
        if k < PM0:
            r2 = _R_V
            g3 = gi * bk[k, 3]
            g4 = gi * bk[k, 4]
            for rr, cr in ((_R_P1, c0), (_R_P2, c1), (r2, c2)):
                ro[rr] -= cr * rc
                s_mat[rr, _R_P1] += cr * g0
                s_mat[rr, _R_P2] += cr * g1
                s_mat[rr, _R_X] += cr * g3
                s_mat[rr, _R_V] += cr * g4
        else:
            r2 = _R_WM
            g3 = gi * (bk[k, 3] + gamma * bk[k, 2])
            for rr, cr in ((_R_P1, c0), (_R_P2, c1), (r2, c2)):
                ro[rr] -= cr * rc
                s_mat[rr, _R_P1] += cr * g0
                s_mat[rr, _R_P2] += cr * g1
                s_mat[rr, _R_WM] += cr * g3
    solve_dense(s_mat, ro)
    for r in range(N_OTHER):
        dy[N_CH + r] = 0.0
    for r in range(N_RED):
        dy[N_CH + _RED[r]] = ro[r]
    dy[N_CH + _O_THM] = gamma * ro[_R_WM]
    for k in range(N_CH):
        dm = 1.0 - gamma * dg[k]
        s = -res[k]
        if k < PM0:
            for c in range(4):
                s += gamma * bk[k, _PUMP_BK[c]] * ro[_PUMP_RC[c]]
        else:
            s += gamma * (bk[k, 0] * ro[_R_P1] + bk[k, 1] * ro[_R_P2]
                          + (bk[k, 3] + gamma * bk[k, 2]) * ro[_R_WM])
        dy[k] = s / dm


@njit(**JIT)
def integrate(y0, t0, t_end, P, prof, t_out, h_max, h_min, step_angle, max_iter, atol,
              rtol, lte_atol, lte_rtol, y_out, stats, y_fail):
    """Integrate from ``y0`` at ``t0`` to ``t_end``; states at ``t_out`` go to ``y_out``.

    atol: per-state absolute Newton tolerance; rtol: relative tolerance. A step is
    converged when max_i |dy_i| / (atol_i + rtol |y_i|) <= 1. The step size follows the
    local error: LTE ~ 2/11 |y - p| with p the quadratic extrapolation through the last
    three points (Milne's device for BDF2, whose error constant is 2/9), accepted when
    max_i LTE_i / (lte_atol_i + lte_rtol |y_i|) <= 1, with the step at most
    ``step_limit(h_max, step_angle, ...)``: the valve-plate timing of the faster shaft.
    ``stats`` receives the counters (S_*); on failure ``y_fail`` holds the last state.

    Parameters
    ----------
    y0 : numpy.ndarray
        The state at ``t0``.
    t0, t_end : float
        The span [s].
    P : numpy.ndarray
        The packed parameters.
    prof : numpy.ndarray
        The input profile table.
    t_out : numpy.ndarray
        The output times [s].
    h_max, h_min : float
        Largest and smallest step [s].
    step_angle : float
        Shaft angle per step [rad] (``step_limit``).
    max_iter : int
        Newton iterations per step at most.
    atol : numpy.ndarray
        Per-state absolute Newton tolerance (SI unit of each state).
    rtol : float
        Relative Newton tolerance.
    lte_atol : numpy.ndarray
        Per-state absolute local-error tolerance.
    lte_rtol : float
        Relative local-error tolerance.
    y_out : numpy.ndarray
        Out: the states at ``t_out``, shape (len(t_out), N_STATE).
    stats : numpy.ndarray
        Out: the counters (S_*), S_STATUS 0 on success.
    y_fail : numpy.ndarray
        Out: the last state where the run failed.

    Returns
    -------
    None
        Everything goes to the output arrays.
    """
    n = N_STATE
    f, dg, bk, ck, e, aux = workspace()
    res = np.zeros(n)
    dy = np.zeros(n)
    s_mat = np.zeros((N_RED, N_RED))
    ro = np.zeros(N_RED)
    u = np.zeros(N_INPUT)
    y_n = y0.copy()
    y_nm1 = y0.copy()
    y_nm2 = y0.copy()
    h_prev2 = 0.0
    n_hist = 1
    y = y0.copy()
    psi = np.zeros(n)
    t = t0
    h_prev = 0.0
    inputs_at(prof, t0, u)
    h_lim = step_limit(h_max, step_angle, u[U_WP], y0[WM])
    h = h_lim * 0.25
    first = True
    j = 0
    n_out = t_out.size
    while j < n_out and t_out[j] <= t0:
        y_out[j, :] = y0
        j += 1
    for q in range(N_STATS):
        stats[q] = 0.0
    while t < t_end - 1e-14:
        h_lim = step_limit(h_max, step_angle, u[U_WP], y_n[WM])
        if h > h_lim:
            h = h_lim
        if h > t_end - t - h_min:
            # the last step ends on t_end: never leave a sliver shorter than h_min
            h = t_end - t
        if first:
            a1 = 1.0
            a2 = 0.0
            bb = 1.0
            w = 0.0
        else:
            w = h / h_prev
            a1 = (1.0 + w) ** 2 / (1.0 + 2.0 * w)
            a2 = -w * w / (1.0 + 2.0 * w)
            bb = (1.0 + w) / (1.0 + 2.0 * w)
        gamma = h * bb
        t1 = t + h
        inputs_at(prof, t1, u)
        for i in range(n):
            psi[i] = a1 * y_n[i] + a2 * y_nm1[i]
            if n_hist >= 3:
                # predictor: the quadratic through the last three points (the one the
                # error estimate compares with): at neutral 1.76 Newton iterations a
                # step instead of 2.0 with the line, the CTQs within 0.003 of each other
                d1 = (y_n[i] - y_nm1[i]) / h_prev
                d0 = (y_nm1[i] - y_nm2[i]) / h_prev2
                y[i] = y_n[i] + h * d1 + h * (h + h_prev) * (d1 - d0) / (h_prev + h_prev2)
            else:
                y[i] = y_n[i] + w * (y_n[i] - y_nm1[i])
        for i in range(N_PRESSURE):
            if y[i] < P_MIN:
                y[i] = P_MIN
        converged = False
        finite = True
        it = 0
        y[THP] = psi[THP] + gamma * u[U_WP]
        err_prev = 0.0
        while it < max_iter:
            it += 1
            y[THM] = psi[THM] + gamma * y[WM]
            evaluate(y, u, P, f, dg, bk, ck, e, True, aux)
            for i in range(n):
                res[i] = y[i] - psi[i] - gamma * f[i]
            newton_solve(gamma, res, dg, bk, ck, e, dy, s_mat, ro)
            err = 0.0
            for i in range(n):
                y_old = y[i]
                y[i] += dy[i]
                if i < N_PRESSURE and y[i] < P_MIN:
                    y[i] = P_MIN
                r = abs(y[i] - y_old) / (atol[i] + rtol * abs(y[i]))
                if not (r < 1e300):
                    finite = False
                if r > err:
                    err = r
            if not finite:
                break
            # stop when the remaining error, estimated from the contraction rate
            # theta of successive updates (Hairer & Wanner II, IV.8), is below tolerance
            if err <= 1.0 and it == 1:
                converged = True
                break
            if it > 1:
                theta = err / err_prev if err_prev > 0.0 else 0.0
                if err <= 1e-3 or (theta < 0.9 and theta / (1.0 - theta) * err <= 1.0):
                    converged = True
                    break
            err_prev = err
        stats[S_ITERS] += it
        if it > stats[S_MAX_ITERS]:
            stats[S_MAX_ITERS] = it
        lte_ok = True
        fac = 2.0
        if converged and n_hist >= 3:
            # local error estimate against the quadratic extrapolation (divided differences)
            lte = 0.0
            for i in range(n):
                d1 = (y_n[i] - y_nm1[i]) / h_prev
                d0 = (y_nm1[i] - y_nm2[i]) / h_prev2
                d2 = (d1 - d0) / (h_prev + h_prev2)
                pr = y_n[i] + h * d1 + h * (h + h_prev) * d2
                r = (2.0 / 11.0) * abs(y[i] - pr) / (lte_atol[i] + lte_rtol * abs(y[i]))
                if r > lte:
                    lte = r
            fac = 0.9 * (lte + 1e-12) ** (-1.0 / 3.0)
            if fac > 2.0:
                fac = 2.0
            if fac < 0.2:
                fac = 0.2
            if lte > 1.0:
                lte_ok = False
        if converged and lte_ok:
            # positivity: BDF2's history term can overshoot a fast decompression below
            # zero absolute pressure, which the exact solution never reaches; such a
            # step is retried smaller instead of being accepted (resolves cavitation)
            for i in range(N_PRESSURE if P[K.AIR_FRACTION] > 0.0 else 0):
                if y[i] < -P_UNDERSHOOT:
                    lte_ok = False
                    fac = 0.5
                    break
                if y[i] < 0.0:
                    y[i] = 0.0      # round-off of a volume cavitated to vacuum
        if converged and lte_ok and h > UNDERSHOOT_MIN_STEP_S:
            # a chamber that empties into a side cannot fall far below the lower of its
            # last value and the side pressures within one step unless BDF2 overshoots
            # (its history term extrapolates a fast decompression): retry shorter
            low = min(y[P1], y[P2])
            for i in range(N_CH):
                if y[i] < UNDERSHOOT_FRACTION * min(y_n[i], low):
                    lte_ok = False
                    fac = 0.5
                    break
        if converged and lte_ok:
            while j < n_out and t_out[j] <= t1 + 1e-14:
                s = (t_out[j] - t) / h
                for i in range(n):
                    y_out[j, i] = y_n[i] + s * (y[i] - y_n[i])
                j += 1
            for i in range(n):
                y_nm2[i] = y_nm1[i]
                y_nm1[i] = y_n[i]
                y_n[i] = y[i]
            h_prev2 = h_prev
            h_prev = h
            n_hist += 1
            t = t1
            first = False
            stats[S_STEPS] += 1
            h = min(fac * h, h_lim)
        else:
            if converged:
                stats[S_LTE_REJECTED] += 1
                h *= fac
            else:
                stats[S_REJECTED] += 1
                h *= 0.25
            # only a rejected step can fail the run: an accepted one that reached t_end
            # may have been short (the end of a chunk of ``simulate.extend``)
            if h < h_min:
                stats[S_STATUS] = STATUS_NEWTON_FAILED if finite else STATUS_NONFINITE
                stats[S_T_FAIL] = t1
                y_fail[:] = y
                return
    while j < n_out:
        y_out[j, :] = y_n
        j += 1
    stats[S_STATUS] = STATUS_OK
