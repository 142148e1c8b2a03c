"""Deep ensemble of multilayer perceptrons (torch) for the four CTQs.

* Inputs: each design parameter mapped onto [-1, 1] over the trained design space
  (log-scaled where the space says so).
* Outputs: the four CTQs, log-transformed where a CTQ is positive and spans a decade or
  more, then standardised (``base.TargetTransform``); one network predicts all four.
* Ensemble: ``n_members`` networks that differ only in their initialisation seed
  (Lakshminarayanan et al., NeurIPS 2017); the members' spread, scaled per CTQ so that
  mean +- 1.96 std holds 95 % of the validation designs (``base.std_scale``; a raw
  spread of a few members understates the error), is the reported uncertainty
  (``<ctq>_std``), mapped back to CTQ units by the delta method.
* Training: Adam on the mean squared error, full batch, early stopping on a seeded
  validation split of the training designs (each member keeps its best epoch). All
  members train together as one batched tensor program, so a 1000-design set trains in
  seconds on one core. ``random_state`` fixes the split and every member's seed.
* Prediction runs on float32 copies of the weights (torch batched matrix products, no
  autograd), which is what makes 10^5 designs per second on one core possible; save/load stores
  the same float32 tensors, so a loaded model predicts bit-for-bit the same.

Saved as ``model.json`` (hyper-parameters, scalers, design space, version) plus
``weights.pt`` (a dict of plain tensors, read with ``torch.load(weights_only=True)``).
"""
from __future__ import annotations

import os

import numpy as np

from .base import Surrogate, TargetTransform, std_scale

WEIGHTS_FILE = "weights.pt"


def _activation(name: str):
    import torch
    try:
        return {"tanh": torch.tanh, "silu": torch.nn.functional.silu}[name]
    except KeyError:
        raise ValueError(f"activation {name!r} is not 'tanh' or 'silu'") from None


class MLPEnsemble(Surrogate):
    """Deep ensemble of MLPs with early stopping.

    Parameters
    ----------
    hidden : widths of the hidden layers.
    n_members : ensemble size (networks with different initial seeds).
    activation : 'tanh' or 'silu'.
    lr, weight_decay : Adam step size and L2 penalty.
    max_epochs, patience : epoch budget and early-stopping patience (epochs without a
        better validation loss).
    val_fraction : share of the training designs held out for early stopping.
    target_transform : 'auto' (log where a CTQ spans a decade), 'log' or 'none'.
    per_target : one network per CTQ and member (each stops early on its own CTQ's
        validation loss), instead of one network with four outputs per member.
    random_state : seed of the validation split and of the members' initialisation.
    threads : torch CPU threads while training (default 1: the batched tensors are
        small, more threads only contend; None leaves torch's setting).
    """

    name = "mlp"
    supports_std = True

    def __init__(self, hidden=(32, 32), n_members: int = 4, activation: str = "tanh",
                 lr: float = 3e-3, weight_decay: float = 0.0, max_epochs: int = 3000,
                 patience: int = 300, val_fraction: float = 0.15,
                 target_transform: str = "auto", per_target: bool = True,
                 random_state: int = 0, threads: int | None = 1):
        self.hidden = hidden
        self.n_members = n_members
        self.activation = activation
        self.lr = lr
        self.weight_decay = weight_decay
        self.max_epochs = max_epochs
        self.patience = patience
        self.val_fraction = val_fraction
        self.target_transform = target_transform
        self.per_target = per_target
        self.random_state = random_state
        self.threads = threads

    # --- training ------------------------------------------------------------------
    def _inputs(self, X: np.ndarray) -> np.ndarray:
        return 2.0 * self.space_.to_unit(X) - 1.0

    def _fit(self, X, Y):
        self._fit_targets(self._inputs(X), Y)

    def _fit_targets(self, U: np.ndarray, Y: np.ndarray, progress=None) -> None:
        """Train on scaled inputs U (n, d) and raw targets Y (n, k)."""
        import torch
        if self.n_members < 1:
            raise ValueError(f"n_members must be >= 1, got {self.n_members}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must lie in [0, 1), got {self.val_fraction}")
        act = _activation(self.activation)
        old_threads = torch.get_num_threads()
        if self.threads:
            torch.set_num_threads(int(self.threads))
        try:
            self.transform_ = TargetTransform.fit(Y, self.target_transform)
            Z = self.transform_.forward(Y)
            rng = np.random.default_rng(self.random_state)
            n = len(U)
            n_val = int(round(self.val_fraction * n)) if n >= 10 else 0
            perm = rng.permutation(n)
            val, tr = perm[:n_val], perm[n_val:]
            gen = torch.Generator().manual_seed(int(self.random_state))
            K = Z.shape[1]
            M = self.n_members * (K if self.per_target else 1)
            sizes = [U.shape[1], *[int(h) for h in self.hidden], 1 if self.per_target else K]
            params = []
            for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
                bound = 1.0 / np.sqrt(a)          # torch.nn.Linear's default init
                W = (torch.rand(M, a, b, generator=gen, dtype=torch.float64) * 2 - 1) * bound
                c = (torch.rand(M, 1, b, generator=gen, dtype=torch.float64) * 2 - 1) * bound
                params += [W.requires_grad_(), c.requires_grad_()]
            Ut = torch.as_tensor(U, dtype=torch.float64)
            Zt = torch.as_tensor(Z, dtype=torch.float64)
            if self.per_target:   # net m learns CTQ m % K: targets (M, n, 1)
                Zt = Zt.T.repeat(self.n_members, 1).unsqueeze(-1)
                Ztr, Zva = Zt[:, tr], (Zt[:, val] if n_val else Zt[:, tr])
            else:
                Ztr, Zva = Zt[tr], (Zt[val] if n_val else Zt[tr])
            Xtr = Ut[tr]
            Xva = Ut[val] if n_val else Xtr

            def forward(x):
                h = x.unsqueeze(0).expand(M, -1, -1)
                for i in range(0, len(params) - 2, 2):
                    h = act(torch.baddbmm(params[i + 1], h, params[i]))
                return torch.baddbmm(params[-1], h, params[-2])

            opt = torch.optim.Adam(params, lr=self.lr, weight_decay=self.weight_decay)
            best = torch.full((M,), float("inf"), dtype=torch.float64)
            best_params = [p.detach().clone() for p in params]
            since = torch.zeros(M, dtype=torch.long)
            epochs = 0
            for epoch in range(int(self.max_epochs)):
                opt.zero_grad()
                loss = ((forward(Xtr) - Ztr) ** 2).mean(dim=(1, 2))
                loss.sum().backward()
                opt.step()
                with torch.no_grad():
                    vloss = ((forward(Xva) - Zva) ** 2).mean(dim=(1, 2))
                    better = vloss < best
                    best = torch.where(better, vloss, best)
                    since = torch.where(better, torch.zeros_like(since), since + 1)
                    if better.any():
                        for bp, p in zip(best_params, params):
                            bp[better] = p.detach()[better]
                epochs = epoch + 1
                if progress is not None and epoch % 50 == 0:
                    progress(epoch, float(best.mean()))
                if bool((since > self.patience).all()):
                    break
            self.weights_ = [p.numpy().astype(np.float32) for p in best_params]
            self.val_loss_ = best.tolist()
            self.n_epochs_ = epochs
            self.n_val_ = int(n_val)
            self.std_scale_ = np.ones(K)
            if n_val >= 10:   # calibrate the spread on the designs no member trained on
                out = self._forward_np(U[val]).astype(np.float64)
                self.std_scale_ = std_scale(out.mean(axis=0) - Z[val], out.std(axis=0))
        finally:
            torch.set_num_threads(old_threads)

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

    def _predict_scaled(self, U: np.ndarray, return_std: bool):
        out = self._forward_np(U).astype(np.float64)
        zmean = out.mean(axis=0)
        zstd = out.std(axis=0) * getattr(self, "std_scale_", 1.0) if return_std else None
        return self.transform_.inverse(zmean, zstd)

    def _predict(self, X, return_std):
        return self._predict_scaled(self._inputs(X), return_std)

    # --- persistence -----------------------------------------------------------------
    def _save_state(self, path):
        import torch
        tensors = {f"p{i}": torch.from_numpy(w) for i, w in enumerate(self.weights_)}
        torch.save(tensors, os.path.join(path, WEIGHTS_FILE))
        return {"transform": self.transform_.to_dict(), "weights_file": WEIGHTS_FILE,
                "n_weights": len(self.weights_), "val_loss": self.val_loss_,
                "n_epochs": self.n_epochs_, "n_val": self.n_val_,
                "std_scale": np.asarray(self.std_scale_).tolist()}

    def _load_state(self, state, path):
        import torch
        tensors = torch.load(os.path.join(path, state["weights_file"]), weights_only=True)
        self.weights_ = [tensors[f"p{i}"].numpy().astype(np.float32)
                         for i in range(state["n_weights"])]
        self.transform_ = TargetTransform.from_dict(state["transform"])
        self.val_loss_ = state.get("val_loss")
        self.n_epochs_ = state.get("n_epochs")
        self.n_val_ = state.get("n_val")
        self.std_scale_ = np.asarray(state.get("std_scale", [1.0] * len(self.transform_.log)))
