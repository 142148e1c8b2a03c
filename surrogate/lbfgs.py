"""Limited-memory BFGS on a batch of independent problems at once (torch).

``minimize_batch`` minimises B separate smooth functions f_j(theta_j), theta_j in R^P,
that one call evaluates together (an ensemble of networks as one batched tensor program:
``mlp.MLPEnsemble(solver="lbfgs")``). Each problem keeps its own curvature pairs, step
and stopping test; only the evaluations are shared, so the result of problem j does not
depend on the others (up to the floating-point order of the batched kernels).

* Direction: the two-loop recursion of L-BFGS (Nocedal & Wright, *Numerical
  Optimization*, 2nd ed., Springer 2006, Algorithm 7.4) over the last ``memory`` pairs
  (s, y), initial matrix gamma I with gamma = s'y / y'y of the newest pair (their eq.
  7.20); a pair with s'y <= 1e-10 y'y is not stored (their section 7.2), a direction that
  is not a descent direction is replaced by -g and the memory of that problem cleared.
* Step: a weak Wolfe line search by bracketing and bisection (Armijo constant 1e-4,
  curvature constant 0.9; Lewis & Overton, Math. Program. 141, 2013, section 4.2), first
  trial 1, the very first of a problem 1 / ||d|| (scipy's L-BFGS-B does the same). The
  curvature condition keeps every stored pair's s'y > 0.
* Stopping, per problem, as scipy's L-BFGS-B (``scipy.optimize.minimize(method=
  "L-BFGS-B")``, which scikit-learn's ``MLPRegressor(solver="lbfgs")`` calls): the
  largest gradient component at most ``gtol``, or a relative decrease of f below
  ``ftol``, or ``max_iter`` iterations, or a line search that found no Wolfe step in
  ``max_ls`` trials (the best point that decreased f is kept).
"""
from __future__ import annotations

import numpy as np

C1, C2 = 1e-4, 0.9
"""The Armijo (sufficient decrease) and curvature constants of the Wolfe conditions."""


def minimize_batch(fun, theta0, max_iter: int = 1000, memory: int = 10,
                   gtol: float = 1e-5, ftol: float = 2.220446049250313e-09,
                   max_ls: int = 25):
    """Minimise B independent functions by L-BFGS (module docstring).

    Parameters
    ----------
    fun : callable
        ``fun(theta, rows) -> (f, g)``: for the parameter vectors ``theta`` (b, P) of the
        problems ``rows`` (a long tensor of b indices into the batch), their values f (b,)
        and gradients g (b, P), same dtype as ``theta``.
    theta0 : torch.Tensor, shape (B, P)
        Starting points (floating point; float64 is what the stopping tolerances suit).
    max_iter : int, default 1000
        Iterations per problem (each one line search).
    memory : int, default 10
        Curvature pairs kept per problem (scipy's ``maxcor``).
    gtol : float, default 1e-5
        Stop a problem when max |g| <= gtol.
    ftol : float, default 2.22e-9
        Stop a problem when (f_old - f_new) / max(|f_old|, |f_new|, 1) <= ftol (scipy's
        default ``ftol``).
    max_ls : int, default 25
        Trials of one line search before the problem stops.

    Returns
    -------
    theta : torch.Tensor, shape (B, P)
        The final points.
    f : torch.Tensor, shape (B,)
        Their function values.
    n_iter : numpy.ndarray of int, shape (B,)
        Iterations each problem ran.

    Examples
    --------
    Two quadratics f_j(x) = sum_i c_ji (x_i - 1)^2 with different curvatures c_j; both
    reach their minimum x = 1 (to 1e-6: the relative decrease test stops them there):

    >>> import torch
    >>> c = torch.tensor([[1.0, 10.0, 100.0], [2.0, 3.0, 4.0]], dtype=torch.float64)
    >>> def fun(x, rows):
    ...     return (c[rows] * (x - 1) ** 2).sum(1), 2 * c[rows] * (x - 1)
    >>> x, f, it = minimize_batch(fun, torch.zeros(2, 3, dtype=torch.float64), gtol=1e-10)
    >>> bool((x - 1).abs().max() < 1e-6), bool((f < 1e-12).all())
    (True, True)
    """
    import torch
    theta = theta0.detach().clone()
    B, P = theta.shape
    dt = theta.dtype
    ids = torch.arange(B)                    # the problems still running, in this order
    f, g = fun(theta, ids)
    f, g = f.detach().clone(), g.detach().clone()
    f_out = f.clone()
    n_iter = np.zeros(B, dtype=int)
    x = theta.clone()                        # the running problems' state, compacted
    S = torch.zeros(memory, B, P, dtype=dt)
    Yh = torch.zeros(memory, B, P, dtype=dt)
    rho = torch.zeros(memory, B, dtype=dt)
    gamma = torch.ones(B, dtype=dt)
    fresh = torch.ones(B, dtype=torch.bool)           # no pair yet: first step 1 / ||d||
    slot = 0                  # the ring buffer's next slot (every running problem writes it)

    def retire(stop):
        nonlocal ids, x, f, g, S, Yh, rho, gamma, fresh
        gone = ids[stop]
        theta[gone], f_out[gone] = x[stop], f[stop]
        keep = ~stop
        ids, x, f, g = ids[keep], x[keep], f[keep], g[keep]
        S, Yh, rho = S[:, keep], Yh[:, keep], rho[:, keep]
        gamma, fresh = gamma[keep], fresh[keep]
    retire(~(g.abs().amax(dim=1) > gtol))
    for _ in range(int(max_iter)):
        b = len(ids)
        if b == 0:
            break
        d = -_two_loop(g, S, Yh, rho, gamma, slot)
        gd = (g * d).sum(1)
        bad = ~(gd < 0)
        if bad.any():                      # not a descent direction: steepest descent
            d[bad] = -g[bad]
            gd[bad] = -(g[bad] ** 2).sum(1)
            rho[:, bad] = 0.0
            fresh |= bad
        t = torch.ones(b, dtype=dt)
        if fresh.any():
            t = torch.where(fresh, (1.0 / d.norm(dim=1).clamp_min(1e-300)).clamp(max=1.0), t)
        lo = torch.zeros_like(t)
        hi = torch.full_like(t, float("inf"))
        new_x, new_f, new_g = x, f, g
        done = torch.zeros(b, dtype=torch.bool)       # a Wolfe step found
        moved = torch.zeros(b, dtype=torch.bool)      # a decrease found (the fallback)
        todo = torch.arange(b)
        for trial in range(int(max_ls)):
            xt = x[todo] + t[todo, None] * d[todo]
            ft, gt = fun(xt, ids[todo])
            ft, gt = ft.detach(), gt.detach()
            f0, gd0 = f[todo], gd[todo]
            fin = torch.isfinite(ft)
            armijo = fin & (ft <= f0 + C1 * t[todo] * gd0)
            curv = (gt * d[todo]).sum(1) >= C2 * gd0
            ok = armijo & curv
            if trial == 0 and bool(ok.all()):          # the common case: the unit step
                new_x, new_f, new_g = xt, ft, gt
                done[:] = True
                moved[:] = True
                break
            if trial == 0:
                new_x, new_f, new_g = x.clone(), f.clone(), g.clone()
            take = ok | (armijo & (ft < new_f[todo]))
            idx = todo[take]
            new_x[idx], new_f[idx], new_g[idx] = xt[take], ft[take], gt[take]
            moved[idx] = True
            done[todo[ok]] = True
            # bracket: too long (no sufficient decrease) -> hi; too short (still steep) -> lo
            long_, short = ~armijo, armijo & ~curv
            tt = t[todo]
            hi[todo] = torch.where(long_, tt, hi[todo])
            lo[todo] = torch.where(short, tt, lo[todo])
            # next trial: double a short step (no upper end yet), bisect a bracket, and
            # cut a first overshoot to the minimiser of the quadratic through f(0), f'(0)
            # and f(t), kept within [0.1 t, 0.5 t] (Nocedal & Wright eq. 3.57)
            quad = -gd0 * tt * tt / (2.0 * (ft - f0 - gd0 * tt))
            quad = torch.where(fin, quad, 0.1 * tt).nan_to_num(0.5).clamp(0.1 * tt, 0.5 * tt)
            t[todo] = torch.where(torch.isinf(hi[todo]), 2.0 * tt,
                                  torch.where(lo[todo] > 0, 0.5 * (lo[todo] + hi[todo]), quad))
            todo = todo[~ok]
            if len(todo) == 0:
                break
        n_iter[ids.numpy()] += 1
        s, y = new_x - x, new_g - g
        sy, yy = (s * y).sum(1), (y * y).sum(1)
        keep = done & (sy > 1e-10 * yy)
        if bool(keep.all()):
            S[slot], Yh[slot], rho[slot] = s, y, 1.0 / sy
            gamma = sy / yy
            fresh = torch.zeros_like(fresh)
        else:
            k = keep[:, None]
            S[slot] = torch.where(k, s, 0.0)
            Yh[slot] = torch.where(k, y, 0.0)
            rho[slot] = torch.where(keep, 1.0 / torch.where(keep, sy, 1.0), 0.0)
            gamma = torch.where(keep, sy / torch.where(keep, yy, 1.0), gamma)
            fresh = fresh & ~keep
        slot = (slot + 1) % memory
        rel = (f - new_f) / torch.clamp(torch.maximum(f.abs(), new_f.abs()), min=1.0)
        x, f, g = new_x, new_f, new_g
        stop = (g.abs().amax(dim=1) <= gtol) | (rel <= ftol) | ~moved
        if bool(stop.any()):
            retire(stop)
    if len(ids):
        theta[ids], f_out[ids] = x, f
    return theta, f_out, n_iter


def _two_loop(g, S, Yh, rho, gamma, slot):
    """H g by the two-loop recursion over the ring buffer (newest pair at slot - 1);
    pairs with rho = 0 (empty or not stored) drop out."""
    m = S.shape[0]
    order = [(slot - 1 - i) % m for i in range(m)]          # newest first
    q = g.clone()
    alphas = []
    for i in order:
        a = rho[i] * (S[i] * q).sum(1)
        q -= a[:, None] * Yh[i]
        alphas.append(a)
    r = gamma[:, None] * q
    for i, a in zip(reversed(order), reversed(alphas)):
        b = rho[i] * (Yh[i] * r).sum(1)
        r += S[i] * (a - b)[:, None]
    return r
