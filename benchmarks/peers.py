"""The models of a model directory against the off-the-shelf peers, on the same designs.

    python benchmarks/peers.py --dataset DIR --models MODELDIR [--seeds 3] [--csv FILE]
        [--fit NAME ...] [--verify DIR2]

The peers a user would otherwise reach for, fitted on the training designs of
``MODELDIR/split.json`` with unit-cube inputs and standardised targets:
- scikit-learn's ``GaussianProcessRegressor`` with an ARD RBF kernel (``surrogate.peer``,
  the report's peer row);
- scikit-learn's ``MLPRegressor``, 64 x 64 tanh, L-BFGS, ``--seeds`` seeds averaged (the
  MLP of issue 37's table).

Every saved model of MODELDIR and both peers are scored on the interior test designs
(held out, not the calibration half) and on the boundary test designs (the faces and
corners no training saw). ``--fit NAME`` also fits registry model NAME with its class
defaults on the same training designs (``fitted NAME``: a model as today's code trains
it, beside the saved ones); ``--fit NAME:JSON`` with those hyper-parameters.
``--verify DIR2`` also scores everything on a second data set of the same design space
that neither the training nor any choice saw: its designs (``verify interior``) and its
boundary test set (``verify boundary``), every one of them. Prints R^2 per CTQ and set, the largest neutral-pressure error on
the boundary, and which saved model beats or trails each peer on every column (issue 37's
"at least scikit-learn's on every CTQ, inside and on the boundary"). Accuracy only: no
time is printed.
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))



class SklearnMLP:
    """scikit-learn's MLP (64 x 64 tanh, L-BFGS), one network per seed, means averaged."""

    def __init__(self, space, seeds: int = 3):
        self.space, self.seeds = space, seeds

    def fit(self, X: pd.DataFrame, Y: pd.DataFrame):
        from sklearn.neural_network import MLPRegressor
        U = self.space.to_unit(X[list(self.space.names)].to_numpy(float))
        self.mu, self.sd = Y.mean().to_numpy(), Y.std().to_numpy()
        Z = (Y.to_numpy(float) - self.mu) / self.sd
        self.nets = [MLPRegressor(hidden_layer_sizes=(64, 64), activation="tanh", solver="lbfgs",
                                  max_iter=5000, random_state=s).fit(U, Z)
                     for s in range(self.seeds)]
        self.columns = list(Y.columns)
        return self

    def predict(self, X: pd.DataFrame) -> pd.DataFrame:
        U = self.space.to_unit(X[list(self.space.names)].to_numpy(float))
        Z = np.mean([n.predict(U) for n in self.nets], axis=0)
        return pd.DataFrame(Z * self.sd + self.mu, columns=self.columns)


def scores(name: str, model, sets: dict) -> list[dict]:
    """R^2 per CTQ and set, and the largest neutral error on each set."""
    from sklearn.metrics import r2_score

    from highfid.ctq import NEUTRAL_CTQS
    from surrogate.data import CTQS
    rows = []
    for k, d in sets.items():
        P = model.predict(d.X)
        row = {"model": name, "set": k, "n": len(d.X)}
        for c in CTQS:
            row[c] = r2_score(d.Y[c].to_numpy(), P[c].to_numpy())
        row["max_neutral_err_psi"] = max(float(np.max(np.abs(P[c].to_numpy() - d.Y[c].to_numpy())))
                                         for c in NEUTRAL_CTQS)
        rows.append(row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--models", required=True)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--csv")
    ap.add_argument("--fit", action="append", default=[], metavar="NAME[:JSON]",
                    help="also fit this registry model with its class defaults, or with "
                    "the hyper-parameters JSON, e.g. 'mlp:{\"solver\": \"lbfgs\"}'")
    ap.add_argument("--verify", metavar="DIR2",
                    help="a second data set of the same space, scored whole")
    args = ap.parse_args(argv)
    from pipelines.jobs.evaluation import load_data, load_split_data
    from pipelines.tracking.model_dir import check_complete, read_split
    from surrogate.data import CTQS
    from surrogate.peer import PEER_NAME, SklearnGP
    from surrogate.registry import load_model
    names = list(check_complete(args.models)["parts"])
    data = load_split_data(args.dataset, args.models)
    sets = {"interior": data.test}
    if data.boundary_test is not None:
        sets["boundary"] = data.boundary_test
    if args.verify:
        v = load_data(args.verify)
        if v.manifest.get("space_hash") != data.manifest.get("space_hash"):
            raise SystemExit(f"--verify {args.verify}: its design space differs from "
                             f"{args.dataset}'s")
        sets["verify interior"] = v.ds
        if v.boundary is not None:
            sets["verify boundary"] = v.boundary
    rows = []
    for n in names:
        rows += scores(n, load_model(str(Path(args.models) / n)), sets)
    tr = data.train
    from pipelines.jobs.training import fit_model
    for spec in args.fit:
        n, _, hyper = spec.partition(":")
        model, _ = fit_model(n, json.loads(hyper) if hyper else {}, 0, tr.X, tr.Y,
                             data.ds.space)
        names.append(f"fitted {spec}")
        rows += scores(f"fitted {spec}", model, sets)
    rows += scores(PEER_NAME, SklearnGP().fit(tr.X, tr.Y, space=data.ds.space), sets)
    rows += scores("sklearn_mlp", SklearnMLP(data.ds.space, args.seeds).fit(tr.X, tr.Y), sets)
    t = pd.DataFrame(rows)
    split = read_split(args.models)
    print(f"{args.models}: {split['n_train']} training designs; "
          + ", ".join(f"{k} {len(d.X)} designs" for k, d in sets.items()))
    pd.set_option("display.width", 200)
    print(t.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    for peer in (PEER_NAME, "sklearn_mlp"):
        p = t[t.model == peer].set_index("set")
        for n in names:
            m = t[t.model == n].set_index("set")
            behind = [f"{c} {k} ({m.loc[k, c]:.4f} < {p.loc[k, c]:.4f})"
                      for k in m.index for c in CTQS if m.loc[k, c] < p.loc[k, c]]
            print(f"{n} against {peer}: " + ("at least as good on every CTQ and set"
                                              if not behind else "behind on " + "; ".join(behind)))
    if args.csv:
        t.to_csv(args.csv, index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
