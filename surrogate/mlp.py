"""Deep ensemble of multilayer perceptrons (torch) for the four CTQs.

* Inputs: each design parameter mapped onto the unit cube of the trained design space
  (log-scaled where the space says so; ``MLPEnsemble._inputs``).
* Outputs: the four CTQs, log-transformed where a CTQ is positive and spans a decade or
  more, then standardised (``target_transform.TargetTransform``); one network per CTQ
  (``per_target``).
* Ensemble by cross-fitting: per fold of a ``cv_folds``-fold split of the training
  designs, a group of ``n_members`` networks that differ only in their initialisation
  seed (Lakshminarayanan et al., NeurIPS 2017) trains on the other folds and predicts
  its own fold out of sample. With L-BFGS (the default) ``full_members`` more networks,
  as many as a group has, train on every design and make the prediction: their mean,
  and their spread for the band. With Adam, which needs the folds to stop early on, the
  mean of all groups predicts.
* The band (``<ctq>_std``) is a variance model ``c^2 (a s^2 + b)`` per CTQ, s the members'
  spread, fitted on the out-of-fold residuals of every training design
  (``std_calibration.spread_variance_model``: a part that grows with the spread, a
  constant part for label noise and the misfit all members share, and c >= 1 so that
  mean +- 1.96 std holds 95 % of those residuals); mapped back to CTQ units by the delta
  method. It is calibrated for the prediction actually made: a residual of the
  calibration is the error of an ensemble of ``n_members`` networks on a design it never
  saw, and so is the error of the ``full_members`` = ``n_members`` full-data networks on a
  new design, with the spread measured on as many members. What differs is the training
  set, (cv_folds - 1) / cv_folds of the designs for a group, all of them for the full
  members, so the band errs on the wide side by what the last fifth of the designs
  improves the fit: where label noise dominates, hardly (labels with noise sd 0.3 on 200
  training designs: 93.75-97.5 % of 400 new designs inside, training seeds 0-5 on one
  and two threads, ``tests/test_surrogate_learning.py``); on noise-free labels, 97.5-99 %
  (rms of error / std 0.69-0.87; the same functions, 300 training and 400 new designs).
  Networks that fit the label noise break the premise that one ensemble of
  ``n_members`` errs like the next: at alpha 1e-4 (64 x 64, four outputs, seed 0) the five groups' rms errors against
  the noise-free truth of the first noisy CTQ were 0.24-0.30, the full members' 0.12 and
  the mean of all groups' 0.18, and the band held 98.75 and 99.5 % of the first two noisy
  CTQs with the full members predicting, 98.75 and 99 % with the groups' mean (the
  default's penalties: 0.09-0.10, 0.09 and 0.08).
* Training: full-batch L-BFGS (the default, ``solver="lbfgs"``) on the mean squared error
  plus ``alpha`` / n times the squared weights, each network on every design but its
  group's fold (scikit-learn's ``MLPRegressor`` objective; ``lbfgs.minimize_batch``); or
  Adam with early stopping of each network on the fold next to its group's (each keeps
  its best epoch; the physics MLP's residual network, ``mlp_physics.NET_DEFAULTS``). All
  networks train together as one batched tensor program on one core.
  ``random_state`` fixes the folds and every network's seed.
* The defaults (``MLPEnsemble``) were chosen on out-of-fold NRMSE of the 500-design set
  (``benchmarks/mlp_search.py``), numbers in ``MLPEnsemble``'s docstring.
* Prediction runs on float32 copies of the weights (torch batched matrix products, no
  autograd), which is what makes 10^5 designs per second on one core possible; save/load stores
  the same float32 tensors, so a loaded model predicts bit-for-bit the same.

Saved as ``model.json`` (hyper-parameters, scalers, design space, version) plus
``weights.pt`` (a dict of plain tensors, read with ``torch.load(weights_only=True)``).
A loaded model keeps the hyper-parameters its ``model.json`` names; one saved before
``solver`` or ``full_members`` were among them loads as the Adam ensemble without
full-data members it is (``MLPEnsemble.params_before``), not with today's defaults.
"""
from __future__ import annotations

import os

import numpy as np

from .base import Surrogate
from .std_calibration import spread_variance_model
from .target_transform import TargetTransform

WEIGHTS_FILE = "weights.pt"

ALPHA = (0.03, 0.03, 0.01, 0.03)
"""The default L-BFGS penalty per CTQ (``CTQS`` order), chosen on out-of-fold NRMSE of the
500-design set over alpha 0.01, 0.03, 0.1 (``benchmarks/mlp_search.py``; numbers in
``MLPEnsemble``'s docstring)."""


def _activation(name: str):
    import torch
    try:
        return {"tanh": torch.tanh, "silu": torch.nn.functional.silu}[name]
    except KeyError:
        raise ValueError(f"activation {name!r} is not 'tanh' or 'silu'") from None


class MLPEnsemble(Surrogate):
    """Cross-fitted deep ensemble of MLPs, trained by full-batch L-BFGS (or Adam).

    Lakshminarayanan et al. 2017 (module docstring); the band from
    ``std_calibration.spread_variance_model``, made for the prediction of the full-data
    members (module docstring).

    The defaults were chosen on the out-of-fold NRMSE (rmse / std of the CTQ) of the
    340 training designs of the 500-design set (data-set seed 21: 400 designs inside, 100
    on the boundary; ``benchmarks/mlp_search.py``: seeds 0-2,
    per-CTQ networks, 2 members per group and 2 full members; mean over the four CTQs
    at alpha 0.01 / 0.03 / 0.1, and the training CPU on one core):

    * 32 x 32: 0.129 / 0.123 / 0.135 (12-20 s);
    * 64 x 64: 0.129 / 0.125 / 0.133 (31-43 s);
    * 32 x 32 x 32: 0.124 / 0.119 / 0.128 (25-29 s); per CTQ (neutral F, neutral R,
      start, ripple) 0.179 / 0.177 / 0.192, 0.187 / 0.183 / 0.191, 0.0155 / 0.0171 /
      0.0276, 0.113 / 0.099 / 0.100: each CTQ its best, ``ALPHA``.

    The default scores 0.120 (0.123, 0.131, 0.106 at seeds 0, 1, 2) against 0.179
    (0.171, 0.200, 0.166) for the Adam 32 x 32 ensemble that was the default before, at
    1.1-1.3 times its training CPU (31 s against 24 s on one core). Three members per
    group and three full ones scored 0.125 (32 x 32) at 1.5 times the CPU of two.
    On the held-out designs: ``docs/accuracy.md``.

    Parameters
    ----------
    hidden : tuple of int, default (32, 32, 32)
        Widths of the hidden layers.
    n_members : int, default 2
        Networks per fold (different initial seeds; their spread is the part
        of the uncertainty that grows where the data are sparse).
    activation : {'tanh', 'silu'}, default 'tanh'
        Hidden-layer activation.
    lr : float, default 3e-3
        Adam step size.
    weight_decay : float, default 0.0
        Adam's L2 penalty.
    max_epochs : int, default 3000
        Adam's epoch budget; L-BFGS's iteration budget per network.
    patience : int, default 300
        Adam's early-stopping patience (epochs without a better validation loss).
    cv_folds : int, default 5
        Folds of the training designs; each fold g has its own group of
        ``n_members`` networks that never sees it and predicts it for the calibration
        (L-BFGS: trained on the other folds, 80 % of the designs; Adam: stopped early on
        fold g + 1 and trained on the rest, 60 %).
    target_transform : {'auto', 'log', 'none'}, default 'auto'
        'auto': log where a CTQ spans a decade (``target_transform.TargetTransform``).
    per_target : bool, default True
        One network per CTQ and member (its own penalty, or its own early stopping),
        instead of one network with four outputs per member.
    random_state : int, default 0
        Seed of the folds and of the members' initialisation.
    threads : int or None, default 1
        Torch CPU threads while training (1: the batched tensors are
        small, more threads only contend; None leaves torch's setting).
    solver : {'lbfgs', 'adam'}, default 'lbfgs'
        'lbfgs': full-batch L-BFGS on all designs but the network's own fold, penalty
        ``alpha``, as scikit-learn's ``MLPRegressor`` (``lbfgs.minimize_batch``);
        'adam': early stopping on a validation fold.
    alpha : float or sequence of 4 floats, default ``ALPHA`` (0.03, 0.03, 0.01, 0.03)
        L-BFGS's penalty, ``alpha`` / n times the squared weights; one per CTQ
        (``CTQS`` order) needs ``per_target=True``.
    full_members : int or None, default None
        With ``solver="lbfgs"``, networks trained on every design (seeds of
        their own) that give the prediction and its spread; the cross-fitted groups then
        serve only the out-of-fold residuals that calibrate the band. None: as many as
        ``n_members``, the ensemble the calibration measured (0: the groups' mean
        predicts, as with Adam, which needs their validation folds).

    Raises
    ------
    ValueError
        On ``fit``: an unknown ``activation`` or ``solver``, a bad ``n_members``,
        ``cv_folds``, ``full_members`` or ``alpha`` (one per CTQ with
        ``per_target=False``).
    """

    name = "mlp"
    supports_std = True
    params_before = {"solver": "adam", "alpha": 1e-4, "full_members": 0}
    """Adam (``solver`` arrived with L-BFGS), no full-data members (``full_members``
    arrived later): the ensemble a ``model.json`` without those keys holds."""

    def __init__(self, hidden=(32, 32, 32), n_members: int = 2, activation: str = "tanh",
                 lr: float = 3e-3, weight_decay: float = 0.0, max_epochs: int = 3000,
                 patience: int = 300, cv_folds: int = 5,
                 target_transform: str = "auto", per_target: bool = True,
                 random_state: int = 0, threads: int | None = 1, solver: str = "lbfgs",
                 alpha=ALPHA, full_members: int | None = None):
        self.solver = solver
        self.full_members = full_members
        self.alpha = alpha
        self.hidden = hidden
        self.n_members = n_members
        self.activation = activation
        self.lr = lr
        self.weight_decay = weight_decay
        self.max_epochs = max_epochs
        self.patience = patience
        self.cv_folds = cv_folds
        self.target_transform = target_transform
        self.per_target = per_target
        self.random_state = random_state
        self.threads = threads

    # --- training ------------------------------------------------------------------
    def _inputs(self, X: np.ndarray) -> np.ndarray:
        """The design on the unit cube of the trained space (``inputs_`` "unit"), or on
        [-1, 1] for a model saved before that ("pm1"). The unit cube is scikit-learn's
        ``MLPRegressor`` habit and matters at this initialisation: on the 500-design set a
        64 x 64 tanh network fitted by L-BFGS on 80 % of the designs reached interior
        neutral R^2 0.9968 from [0, 1] and 0.9820 from [-1, 1] (twice the effective
        first-layer weights, more saturated units)."""
        u = self.space_.to_unit(X)
        return u if getattr(self, "inputs_", "unit") == "unit" else 2.0 * u - 1.0

    def _fit(self, X, Y):
        self.inputs_ = "unit"
        self._fit_targets(self._inputs(X), Y)

    def _fit_targets(self, U: np.ndarray, Y: np.ndarray, progress=None) -> None:
        """Train on scaled inputs U (n, d) and raw targets Y (n, k).

        The designs are split into ``cv_folds`` folds; group g of ``n_members`` networks
        trains on every fold but g (L-BFGS), or stops early on fold g + 1 and trains on
        the others but g (Adam), so every design is predicted out of sample by one group
        (cross-fitting) that chose none of its settings on it; with L-BFGS
        ``full_members`` networks more train on every design and predict. Those
        out-of-fold predictions, one per design, calibrate the
        predictive variance (``std_calibration.spread_variance_model``): n residuals
        instead of one validation split's, so the band no longer rests on a few dozen
        designs (a 30-design split left its 95 % band between 0.89 and 0.97 from one
        training seed to the next). Below ``5 * cv_folds`` designs there is one group,
        trained and stopped on every design, and the std is its raw, uncalibrated
        spread."""
        import torch
        if self.n_members < 1:
            raise ValueError(f"n_members must be >= 1, got {self.n_members}")
        if isinstance(self.cv_folds, bool) or not isinstance(self.cv_folds, (int, np.integer)) \
                or not 3 <= self.cv_folds <= 20:
            raise ValueError(f"cv_folds must be an integer in [3, 20], got {self.cv_folds!r}")
        act = _activation(self.activation)
        old_threads = torch.get_num_threads()
        if self.threads:
            torch.set_num_threads(int(self.threads))
        try:
            self.transform_ = TargetTransform.fit(Y, self.target_transform)
            Z = self.transform_.forward(Y)
            rng = np.random.default_rng(self.random_state)
            n = len(U)
            groups = int(self.cv_folds) if n >= 5 * self.cv_folds else 1
            fold = np.zeros(n, dtype=int)
            fold[rng.permutation(n)] = np.arange(n) % groups
            gen = torch.Generator().manual_seed(int(self.random_state))
            K = Z.shape[1]
            per_net = K if self.per_target else 1          # networks per member
            M_groups = groups * self.n_members * per_net
            full = self.n_members if self.full_members is None else self.full_members
            if isinstance(full, bool) or not isinstance(full, (int, np.integer)) or full < 0:
                raise ValueError(f"full_members must be None or an integer >= 0, got "
                                 f"{self.full_members!r}")
            full = int(full) if self.solver == "lbfgs" and groups > 1 else 0
            M = M_groups + full * per_net
            sizes = [U.shape[1], *[int(h) for h in self.hidden], 1 if self.per_target else K]
            params = []
            for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
                bound = 1.0 / np.sqrt(a)          # torch.nn.Linear's default init
                W = (torch.rand(M, a, b, generator=gen, dtype=torch.float32) * 2 - 1) * bound
                c = (torch.rand(M, 1, b, generator=gen, dtype=torch.float32) * 2 - 1) * bound
                params += [W.requires_grad_(), c.requires_grad_()]
            Ut = torch.as_tensor(U, dtype=torch.float32)
            Zt = torch.as_tensor(Z, dtype=torch.float32)
            if self.per_target:   # net j learns CTQ j % K: targets (M, n, 1)
                Zt = Zt.T.repeat(M // K, 1).unsqueeze(-1)
            # net j belongs to group g = j // (n_members * per_net): it stops early on
            # fold g + 1, trains on the others but fold g, whose designs it predicts out
            # of sample for the calibration (its stopping epoch was not chosen on them;
            # one group: every design for everything)
            # (the networks past M_groups train on every design: no fold of their own)
            group = torch.as_tensor(np.arange(M) // (self.n_members * per_net))
            of = torch.as_tensor(fold)[None, :]
            own = of == group[:, None]                                        # (M, n)
            val = of == ((group + 1) % groups)[:, None] if groups > 1 else own
            train = ~(own | val) if groups > 1 else own
            w_tr = train.float() / train.sum(dim=1, keepdim=True)
            w_va = val.float() / val.sum(dim=1, keepdim=True)

            def forward(x, ps=params):
                h = x.unsqueeze(0).expand(M, -1, -1)
                for i in range(0, len(ps) - 2, 2):
                    h = act(torch.baddbmm(ps[i + 1], h, ps[i]))
                return torch.baddbmm(ps[-1], h, ps[-2])

            if self.solver == "lbfgs":
                best_params, epochs = self._lbfgs(params, Ut, Zt, own, groups)
                best = torch.zeros(M)
            elif self.solver != "adam":
                raise ValueError(f"solver {self.solver!r} is not 'adam' or 'lbfgs'")
            else:
                best_params, best, epochs = self._adam(params, forward, Ut, Zt, w_tr, w_va,
                                                       M, progress)
            self.weights_ = [p.numpy().astype(np.float32) for p in best_params]
            self.val_loss_ = best.tolist()
            self.n_epochs_ = epochs
            self.n_groups_ = groups
            self.n_full_ = full * per_net
            self.n_val_ = int(n) if groups > 1 else 0
            self.std_model_ = {"a": np.ones(K), "b": np.zeros(K), "c": np.ones(K)}
            self.oof_ = None
            if groups > 1:   # calibrate the spread on the out-of-fold predictions
                out = self._group_outputs(U)                              # (G, m, n, K)
                oof = out[fold, :, np.arange(n), :]                       # (n, m, K)
                a, b, c = spread_variance_model(oof.mean(axis=1) - Z, oof.std(axis=1))
                self.std_model_ = {"a": a, "b": b, "c": c}
                self.oof_ = self.transform_.inverse(
                    oof.mean(axis=1), c * np.sqrt(a * oof.var(axis=1) + b))
        finally:
            torch.set_num_threads(old_threads)

    def _alphas(self, n_nets: int, k: int) -> np.ndarray:
        """``alpha`` per network: one float for every network, or one per CTQ for the
        per-CTQ networks (net j learns CTQ j % k)."""
        a = np.atleast_1d(np.asarray(self.alpha, dtype=float))
        if a.ndim != 1 or len(a) not in (1, k) or not np.all(np.isfinite(a) & (a >= 0)):
            raise ValueError(f"alpha must be a float >= 0 or {k} of them (one per CTQ), got "
                             f"{self.alpha!r}")
        if len(a) == k and k > 1 and not self.per_target:
            raise ValueError(f"alpha {self.alpha!r} is one per CTQ: it needs one network per "
                             "CTQ (per_target=True); give one float for shared networks")
        return np.resize(a, n_nets) if len(a) == k else np.full(n_nets, a[0])

    def _lbfgs(self, params, Ut, Zt, own, groups):
        """Full-batch L-BFGS on the mean squared error plus ``alpha`` / n times the squared
        weights (the objective of scikit-learn's ``MLPRegressor``, whose solver is scipy's
        L-BFGS-B), each network on all designs but its own fold (no early stopping: the
        penalty regularises). Every network is its own problem with its own curvature
        pairs, line search and stopping test (``lbfgs.minimize_batch``, gradient
        tolerance 1e-4 as scikit-learn's ``tol``), but all are evaluated as one batched
        tensor program in float32 (half the time of float64; on the 500-design set the
        out-of-fold NRMSE of the two agreed to 0.003 over three seeds). Returns (weights,
        the largest number of iterations a network took)."""
        import torch
        from .lbfgs import minimize_batch
        act = _activation(self.activation)
        M = params[0].shape[0]
        train = (~own if groups > 1 else own).float()                     # (M, n)
        n_tr = train.sum(dim=1)
        z = Zt if Zt.dim() == 3 else Zt.unsqueeze(0).expand(M, -1, -1)
        k_out = z.shape[2]
        pen = torch.as_tensor(self._alphas(M, len(self.transform_.log)),
                              dtype=torch.float32) / n_tr                 # alpha / n per net
        shapes = [tuple(p.shape[1:]) for p in params]
        sizes = [int(np.prod(sh)) for sh in shapes]
        theta0 = torch.cat([p.detach().flatten(1) for p in params], dim=1)

        def fun(theta, rows):
            theta = theta.detach().requires_grad_()
            ps = [q.view(-1, *sh) for q, sh in zip(torch.split(theta, sizes, dim=1), shapes)]
            h = Ut.unsqueeze(0).expand(len(rows), -1, -1)
            for i in range(0, len(ps) - 2, 2):
                h = act(torch.baddbmm(ps[i + 1], h, ps[i]))
            r2 = ((torch.baddbmm(ps[-1], h, ps[-2]) - z[rows]) ** 2).sum(dim=2)
            loss = (r2 * train[rows]).sum(dim=1) / (n_tr[rows] * k_out) + pen[rows] * \
                sum((W ** 2).sum(dim=(1, 2)) for W in ps[0::2])
            grad, = torch.autograd.grad(loss.sum(), theta)
            return loss.detach(), grad
        theta, _, its = minimize_batch(fun, theta0, max_iter=int(self.max_epochs), gtol=1e-4)
        out = [q.reshape(-1, *sh) for q, sh in zip(torch.split(theta, sizes, dim=1), shapes)]
        return out, int(its.max())

    def _adam(self, params, forward, Ut, Zt, w_tr, w_va, M, progress):
        """Adam with early stopping of each network on its validation fold: (its best
        epoch's weights, their validation losses, epochs run)."""
        import torch
        opt = torch.optim.Adam(params, lr=self.lr, weight_decay=self.weight_decay)
        best = torch.full((M,), float("inf"), dtype=torch.float32)
        best_params = [p.detach().clone() for p in params]
        since = torch.zeros(M, dtype=torch.long)
        epochs = 0
        for epoch in range(int(self.max_epochs)):
            opt.zero_grad()
            se = ((forward(Ut) - Zt) ** 2).mean(dim=2)                   # (M, n)
            with torch.no_grad():   # the validation loss of the weights of this epoch
                vloss = (se * w_va).sum(dim=1)
                better = vloss < best
                best = torch.where(better, vloss, best)
                since = torch.where(better, torch.zeros_like(since), since + 1)
                if better.any():
                    for bp, p in zip(best_params, params):
                        bp[better] = p.detach()[better]
            if bool((since > self.patience).all()):
                break
            (se * w_tr).sum().backward()
            opt.step()
            epochs = epoch + 1
            if progress is not None and epoch % 50 == 0:
                progress(epoch, float(best.mean()))
        return best_params, best, epochs

    # --- prediction ------------------------------------------------------------------
    def _forward_np(self, U: np.ndarray) -> np.ndarray:
        """(members, n, k) network outputs in the transformed target space."""
        import torch
        W = self._torch_weights()
        act = _activation(self.activation)
        with torch.no_grad():
            h = torch.from_numpy(np.ascontiguousarray(U, dtype=np.float32))
            h = h.unsqueeze(0).expand(W[0].shape[0], -1, -1)
            for i in range(0, len(W) - 2, 2):
                h = act(torch.baddbmm(W[i + 1], h, W[i]))
            out = torch.baddbmm(W[-1], h, W[-2]).numpy()
        if out.shape[2] == 1:      # per-target nets: (members * K, n, 1) -> (members, n, K)
            k = len(self.transform_.log)
            out = out[:, :, 0].reshape(-1, k, out.shape[1]).transpose(0, 2, 1)
        return out

    def _torch_weights(self):
        import torch
        cache = getattr(self, "_tw", None)
        if cache is None or cache[0] is not self.weights_:
            cache = (self.weights_, [torch.from_numpy(w) for w in self.weights_])
            self._tw = cache
        return cache[1]

    def _outputs(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(groups, members, n, k) outputs of the cross-fitted groups and (members, n, k)
        of the full-data members (None without them), in the transformed target space."""
        out = self._forward_np(U).astype(np.float64)
        n_full = getattr(self, "n_full_", 0)
        if not n_full:
            return out.reshape(self.n_groups_, -1, *out.shape[1:]), None
        full_members = n_full // self._per_net()
        groups, whole = out[:-full_members], out[-full_members:]
        return groups.reshape(self.n_groups_, -1, *out.shape[1:]), whole

    def _per_net(self) -> int:
        return len(self.transform_.log) if self.per_target else 1

    def _group_outputs(self, U: np.ndarray) -> np.ndarray:
        """(groups, members, n, k) outputs of the cross-fitted groups."""
        return self._outputs(U)[0]

    def _predict_scaled(self, U: np.ndarray, return_std: bool):
        """The mean of the full-data members and their spread, or without them the mean
        of every network and the spread within each group (what the out-of-fold
        calibration scaled), averaged over the groups as a variance."""
        out, whole = self._outputs(U)
        if whole is not None:
            zmean, var = whole.mean(axis=0), whole.var(axis=0)
        else:
            zmean, var = out.mean(axis=(0, 1)), out.var(axis=1).mean(axis=0)
        zstd = None
        if return_std:
            sm = self.std_model_
            zstd = sm["c"] * np.sqrt(sm["a"] * var + sm["b"])
        return self.transform_.inverse(zmean, zstd)

    def _predict(self, X, return_std):
        return self._predict_scaled(self._inputs(X), return_std)

    # --- persistence -----------------------------------------------------------------
    def _save_state(self, path):
        import torch
        import io
        tensors = {f"p{i}": torch.from_numpy(w) for i, w in enumerate(self.weights_)}
        buf = io.BytesIO()              # written by Python: a full disk is an OSError
        torch.save(tensors, buf)        # naming the file, not torch's own traceback
        with open(os.path.join(path, WEIGHTS_FILE), "wb") as fh:
            fh.write(buf.getbuffer())
        return {"transform": self.transform_.to_dict(), "weights_file": WEIGHTS_FILE,
                "n_weights": len(self.weights_), "val_loss": self.val_loss_,
                "n_epochs": self.n_epochs_, "n_val": self.n_val_, "n_groups": self.n_groups_,
                "n_full": getattr(self, "n_full_", 0),
                "inputs": getattr(self, "inputs_", "unit"),
                "std_model": {k: np.asarray(v).tolist() for k, v in self.std_model_.items()}}

    def _load_state(self, state, path):
        import torch
        tensors = torch.load(os.path.join(path, state["weights_file"]), weights_only=True)
        self.weights_ = [tensors[f"p{i}"].numpy().astype(np.float32)
                         for i in range(state["n_weights"])]
        self.transform_ = TargetTransform.from_dict(state["transform"])
        self.val_loss_ = state.get("val_loss")
        self.n_epochs_ = state.get("n_epochs")
        self.n_val_ = state.get("n_val")
        self.n_groups_ = int(state.get("n_groups", 1))
        self.n_full_ = int(state.get("n_full", 0))
        self.inputs_ = state.get("inputs", "pm1")      # saved before the unit cube: [-1, 1]
        k = len(self.transform_.log)
        if "std_model" in state:
            self.std_model_ = {key: np.asarray(v, float) for key, v in state["std_model"].items()}
        else:   # saved before the variance model: a pure spread scale
            scale = np.asarray(state.get("std_scale", [1.0] * k), float)
            self.std_model_ = {"a": scale ** 2, "b": np.zeros(k), "c": np.ones(k)}
