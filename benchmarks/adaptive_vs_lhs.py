"""Adaptive against space-filling growth of a data set, scored on one independent test set.

    python benchmarks/adaptive_vs_lhs.py [--start 100 --step 50 --max 500 --test 200]
        [--model gp] [--candidates 20000] [--out out/adaptive_vs_lhs] [--workers 2]

From the same ``--start``-design Latin-hypercube data set, two copies grow by batches of
``--step`` to ``--max`` designs: one by space-filling LHS batches, one by the adaptive rule
(``dataset.adaptive``: the batch where the model trained on the designs so far is least
sure). After each batch the model (``--model``, default the GP) is retrained on all the
usable designs of each copy and scored on the same independent space-filling test set
(``--test`` designs, another seed). Prints, per CTQ, the test RMSE of both against the
number of high-fidelity designs and the fewest adaptive designs that reach the LHS
data set's error at ``--max`` (the ratio of the two sizes); writes ``curves.csv``,
``summary.json`` and ``adaptive_vs_lhs.png`` (test RMSE against designs, one panel per
CTQ). The labels are the full model's: about (test + start + 2 (max - start)) designs.
Re-running with the same ``--out`` resumes the data sets (crash-safe store).
``--reuse DIR`` takes the test set and the LHS arm (data and curve) of an earlier run and
runs the adaptive arm only, from the first ``--start`` designs of DIR's LHS data set (to
compare another adaptive rule on the same labels).
"""
import argparse
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

FAST_GP = {"n_restarts": 2}


def fit(name: str, directory: Path, hyper: dict):
    """The model trained on every usable design of a data set (no held-out part: the
    test set is independent)."""
    from pipelines.jobs.evaluation import read_dataset
    from surrogate.registry import make_model
    ds = read_dataset(str(directory))
    return make_model(name, **hyper).fit(ds.X, ds.Y, ds.space), len(ds.X)


def score(model, test) -> pd.DataFrame:
    from surrogate.metrics import score_frame
    return score_frame(model.name, test.Y, model.predict(test.X))


def copy_start(src: Path, dst: Path, n: int) -> None:
    """The first ``n`` designs (whole batches) of data set ``src`` as a new data set."""
    from dataset import store
    m = store.read_manifest(src)
    keep, count = [], 0
    for b in m["batches"]:
        if count >= n:
            break
        keep.append(b)
        count += b["n"]
    dst.mkdir(parents=True)
    for b in keep:
        shutil.copy2(src / b["file"], dst / b["file"])
    store.write_manifest(dst, {**m, "batches": keep, "seeds": [b["seed"] for b in keep],
                               "n_designs": count, "n_ok": sum(b["n_ok"] for b in keep),
                               "n_failed": sum(b["n_failed"] for b in keep)})


def fewest_reaching(curve: pd.DataFrame, target: float) -> float:
    """The smallest design count from which the RMSE stays at or below ``target`` at
    every larger count (NaN if the last one is above it)."""
    c = curve.sort_values("n_designs")
    above = c[c.rmse > target]
    after = c if above.empty else c[c.n_designs > above.n_designs.max()]
    return float(after.n_designs.min()) if len(after) else float("nan")


def plot(curves: pd.DataFrame, path: Path, ctqs) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(ctqs), figsize=(4.2 * len(ctqs), 3.6))
    for ax, c in zip(axes, ctqs):
        for arm, style in (("lhs", "o-"), ("adaptive", "s-")):
            t = curves[(curves.arm == arm) & (curves.ctq == c)].sort_values("n_designs")
            ax.semilogy(t.n_designs, t.rmse, style, label=arm)
        ax.set_title(c, fontsize=9)
        ax.set_xlabel("high-fidelity designs")
        ax.set_ylabel("test RMSE")
        ax.legend(fontsize=7)
    fig.suptitle("adaptive against LHS growth: error on one independent test set")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--start", type=int, default=100)
    ap.add_argument("--step", type=int, default=50)
    ap.add_argument("--max", type=int, default=500)
    ap.add_argument("--test", type=int, default=200)
    ap.add_argument("--model", default="gp", choices=["gp", "mlp", "hybrid"])
    ap.add_argument("--candidates", type=int, default=20000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--out", default="out/adaptive_vs_lhs")
    ap.add_argument("--reuse", default=None, metavar="DIR",
                    help="test set and LHS arm of an earlier run in DIR; run the adaptive "
                    "arm only")
    args = ap.parse_args(argv)
    if not 2 <= args.start < args.max or args.step < 1:
        print(f"--start {args.start}, --step {args.step}, --max {args.max}: need "
              "2 <= start < max and step >= 1", file=sys.stderr)
        return 2
    from dataset.cluster import dask_client
    from dataset.generate import generate
    from pipelines.jobs.adaptive import adaptive_planner
    from surrogate.data import CTQS
    from pipelines.jobs.evaluation import read_dataset

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    hyper = FAST_GP if args.model == "gp" else {}
    dirs = {"test": out / "test", "lhs": out / "lhs", "adaptive": out / "adaptive"}
    rows = []
    arms = ("lhs", "adaptive")
    if args.reuse:
        old = Path(args.reuse)
        dirs["test"] = old / "test"
        if not dirs["adaptive"].exists():
            copy_start(old / "lhs", dirs["adaptive"], args.start)
        arms = ("adaptive",)
    with dask_client(None, args.workers) as client:
        generate(dirs["test"], args.test, seed=args.seed + 1, batch_size=args.step,
                 client=client)
        if not args.reuse:
            generate(dirs["lhs"], args.start, seed=args.seed, batch_size=args.step,
                     client=client)
        if not dirs["adaptive"].exists():
            shutil.copytree(dirs["lhs"], dirs["adaptive"])
        test = read_dataset(str(dirs["test"]))
        sizes = list(range(args.start, args.max + 1, args.step))
        models = {}
        for n in sizes:
            for arm in arms:
                if n > args.start:
                    planner = None if arm == "lhs" else adaptive_planner(
                        dirs[arm], f"{args.model} on {n - args.step} designs",
                        n_candidates=args.candidates, model=models[arm], info={})
                    generate(dirs[arm], n, client=client, planner=planner)
                models[arm], n_ok = fit(args.model, dirs[arm], hyper)
                s = score(models[arm], test).assign(arm=arm, n_designs=n, n_ok=n_ok)
                rows.append(s)
                print(f"{arm:>8} {n:4d} designs: " + "  ".join(
                    f"{r.ctq[:18]} R^2 {r.r2:.4f} RMSE {r.rmse:.4g}" for r in s.itertuples()),
                    flush=True)
            pd.concat(rows).to_csv(out / "curves.csv", index=False)
    if args.reuse:      # read at the end: the earlier run may have been finishing meanwhile
        prev = pd.read_csv(Path(args.reuse) / "curves.csv")
        rows.append(prev[prev.arm == "lhs"])
    curves = pd.concat(rows, ignore_index=True)
    curves.to_csv(out / "curves.csv", index=False)
    summary = {}
    print(f"\nLHS error at {args.max} designs, and the fewest adaptive designs that reach it:")
    for c in CTQS:
        lhs = curves[(curves.arm == "lhs") & (curves.ctq == c)]
        ada = curves[(curves.arm == "adaptive") & (curves.ctq == c)]
        target = float(lhs[lhs.n_designs == args.max].rmse.iloc[0])
        need = fewest_reaching(ada, target)
        summary[c] = {"lhs_rmse_at_max": target, "adaptive_designs_to_reach": need,
                      "ratio_of_designs": need / args.max if np.isfinite(need) else None,
                      "adaptive_rmse_at_max": float(ada[ada.n_designs == args.max].rmse.iloc[0])}
        reach = f"{need:.0f} designs ({need / args.max:.2f} of LHS)" if np.isfinite(need) \
            else "not reached"
        print(f"  {c:<26} LHS RMSE {target:.4g}; adaptive reaches it with {reach}; adaptive "
              f"RMSE at {args.max}: {summary[c]['adaptive_rmse_at_max']:.4g} "
              f"({summary[c]['adaptive_rmse_at_max'] / target:.2f} of LHS)")
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    plot(curves, out / "adaptive_vs_lhs.png", list(CTQS))
    print(f"curves: {out / 'curves.csv'}; plot: {out / 'adaptive_vs_lhs.png'}")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
