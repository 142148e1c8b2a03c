"""The plain MLP's width, depth and weight penalty chosen on out-of-fold scores of the
training designs (issue 37, item 3: "width, depth and weight decay chosen on out-of-fold
scores (a small search, reproducible by seed)").

    python benchmarks/mlp_search.py --dataset DIR [--grid JSON] [--base JSON]
        [--seeds 0,1,2] [--csv FILE]

Fits ``surrogate.mlp.MLPEnsemble`` on ``hst train``'s training designs of DIR
(``pipelines.jobs.evaluation.load_data``: the held-out designs and the boundary test set
are never trained on) once per seed and point of the grid, the product of the lists in
``--grid`` (default ``DEFAULT_GRID``), over the class defaults with ``--base`` on top.
A point's score is the normalised root-mean-square error of its out-of-fold predictions
(``MLPEnsemble.out_of_fold``: every design predicted by the cross-fitted group that never
saw it), per CTQ (rmse / the CTQ's std over the training designs), averaged over the
seeds. Printed beside it, not used by the choice: the 95 % band's out-of-fold coverage,
the training CPU, and the NRMSE on the calibration halves of the held-out and boundary
designs (``Data.calibration_sets``: the designs the champion is chosen on, never the test
halves ``benchmarks/peers.py`` scores).

The choice: per-CTQ networks (``per_target``, the default) are separate problems, so each
CTQ takes the ``alpha`` of its smallest out-of-fold NRMSE at each architecture (the
other keys of the grid), and the architecture whose CTQs' minima sum smallest wins.
Prints one row per point and seed, the mean table, and that choice as
``MLPEnsemble`` hyper-parameters.
"""
import argparse
import itertools
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

DEFAULT_GRID = {"alpha": [0.01, 0.03, 0.1], "hidden": [[32, 32], [64, 64], [32, 32, 32]]}
"""The search of ``surrogate.mlp``'s defaults: 9 points, about 12 min for three seeds of a
340-design training set on one core."""


def choose(table, ctqs) -> dict:
    """Per architecture, each CTQ's ``alpha`` of smallest mean NRMSE; the architecture
    whose per-CTQ minima sum smallest. ``table``: one row per point (mean over seeds),
    columns ``point`` (JSON) and ``nrmse <ctq>``. Returns the chosen hyper-parameters
    (``alpha`` one per CTQ) with ``score``, the sum of those minima over the CTQs."""
    points = [json.loads(p) for p in table["point"]]
    arch = [json.dumps({k: v for k, v in p.items() if k != "alpha"}, sort_keys=True)
            for p in points]
    best = None
    for a in sorted(set(arch)):
        rows = table[[x == a for x in arch]]
        alphas = [json.loads(p).get("alpha") for p in rows["point"]]
        pick = [int(rows[f"nrmse {c}"].to_numpy().argmin()) for c in ctqs]
        score = sum(float(rows[f"nrmse {c}"].iloc[i]) for c, i in zip(ctqs, pick))
        if best is None or score < best["score"]:
            best = {**json.loads(a), "alpha": [alphas[i] for i in pick], "score": score}
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default=os.environ.get("HST_DATASET"))
    ap.add_argument("--grid", default=json.dumps(DEFAULT_GRID),
                    help="JSON object: hyper-parameter -> list of values (their product)")
    ap.add_argument("--base", default="{}", help="JSON object of fixed hyper-parameters")
    ap.add_argument("--seeds", default="0,1,2", help="random_state of the fits, comma-separated")
    ap.add_argument("--csv", help="write the rows of every point and seed here")
    args = ap.parse_args(argv)
    if not args.dataset:
        print("no data set: pass --dataset DIR (or set HST_DATASET); nothing to measure")
        return 0
    import numpy as np
    import pandas as pd

    from pipelines.jobs.evaluation import load_data
    from surrogate.data import CTQS
    from surrogate.metrics import Z95
    from surrogate.mlp import MLPEnsemble

    grid, base = json.loads(args.grid), json.loads(args.base)
    seeds = [int(s) for s in args.seeds.split(",")]
    data = load_data(args.dataset)
    tr = data.train
    Y = tr.Y[list(CTQS)].to_numpy(float)
    sd = Y.std(axis=0)
    rows = []
    keys = list(grid)
    for values in itertools.product(*(grid[k] for k in keys)):
        point = dict(zip(keys, values))
        for seed in seeds:
            t0 = time.process_time()
            model = MLPEnsemble(**{**base, **point, "random_state": seed}).fit(
                tr.X, tr.Y, space=data.ds.space)
            cpu = time.process_time() - t0
            mean, std = model.out_of_fold()
            nrmse = np.sqrt(np.mean((mean - Y) ** 2, axis=0)) / sd
            row = {"point": json.dumps(point), "seed": seed, "cpu_s": cpu,
                   **{f"nrmse {c}": v for c, v in zip(CTQS, nrmse)},
                   "nrmse mean": float(nrmse.mean()),
                   "oof coverage": float(np.mean(np.abs(mean - Y) <= Z95 * std))}
            for k, d in data.calibration_sets().items():
                P = model.predict(d.X)[list(CTQS)].to_numpy()
                e = np.sqrt(np.mean((P - d.Y[list(CTQS)].to_numpy(float)) ** 2, axis=0)) / sd
                row[f"{k} calibration nrmse mean"] = float(e.mean())
            rows.append(row)
            print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v)
                              for k, v in row.items()}), flush=True)
    t = pd.DataFrame(rows)
    if args.csv:
        t.to_csv(args.csv, index=False)
    mean = t.drop(columns="seed").groupby("point", sort=False).mean().reset_index()
    pd.set_option("display.width", 250)
    pd.set_option("display.max_columns", 30)
    print(f"{args.dataset}: {len(tr.X)} training designs, seeds {seeds}, base {base}; "
          "means over the seeds:")
    print(mean.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    if "alpha" in grid and base.get("per_target", True):
        best = choose(mean, CTQS)
        score = best.pop("score")
        print(f"chosen (per CTQ the alpha of the smallest out-of-fold NRMSE, CTQS order; "
              f"the architecture of the smallest sum {score:.4f}): {json.dumps(best)}")
    else:
        best = mean.loc[mean["nrmse mean"].idxmin()]
        print(f"smallest mean out-of-fold NRMSE {best['nrmse mean']:.4f} at {best['point']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
