"""Interior and boundary error against data-set size and boundary share (issue 22).

    python benchmarks/boundary_share.py --lhs DIR --boundary DIR
        [--sizes 100,200,400] [--shares 0,0.25,0.5] [--models rom,mlp,gp,hybrid]
        [--out out/boundary_share]

Two labelled pools: ``--lhs`` the Latin-hypercube designs of a data set made with
``--boundary-share 0``, and ``--boundary`` a data set's boundary test set (each
coordinate at a bound with probability 0.6), or, when it has none, all its designs (a
data set of boundary designs only). One data set can be both: ``hst dataset generate
--dir P --n 700 --seed 0 --boundary-share 0 --boundary-test 0.4286`` (400 LHS and 300
boundary designs), then ``--lhs P
--boundary P`` (the session-7 numbers came from two such pools made by a script: 396 and
298 labelled designs). Fixed test designs: the interior held-out 20 % of the LHS pool
(``Dataset.heldout_mask``) and a hash-chosen third of the boundary pool; each half of
both calibrates the intervals and chooses the champion (as ``hst train`` does), the
other half scores. A data set of N generated designs at share s is mimicked as (1 - s) N
LHS designs, 80 % of them training (the rest would be held out), plus s N boundary
designs, all training: the first ones in hash order, so sizes and shares are nested.

Prints, per (N, share, model incl. the per-CTQ champion) and CTQ, R^2, max error and
95 %-band coverage inside the space and on the boundary, and writes them to
``boundary_share.csv`` with a plot of 1 - R^2 against N (``boundary_share.png``).
This is a measurement, not a test; it takes about 25 min on two cores.
"""
import argparse
import os
import sys

import numpy as np
import pandas as pd


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lhs", default=os.environ.get("HST_LHS_POOL"))
    ap.add_argument("--boundary", default=os.environ.get("HST_BOUNDARY_POOL"))
    ap.add_argument("--sizes", default="100,200,400")
    ap.add_argument("--shares", default="0,0.25,0.5")
    ap.add_argument("--models", default="rom,mlp,gp,hybrid")
    ap.add_argument("--boundary-test", type=float, default=1 / 3,
                    help="share of the boundary pool kept as test designs")
    ap.add_argument("--out", default="out/boundary_share")
    args = ap.parse_args(argv)
    if not args.lhs or not args.boundary:
        print("pass --lhs DIR and --boundary DIR (labelled pools); nothing to measure")
        return 0
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    from pipelines.jobs.evaluation import Data, calibration_mask, read_dataset
    from pipelines.jobs.training import calibrate_interval, compose_champion, fit_model
    from surrogate.data import Dataset, hash_order
    from surrogate.metrics import score_frame

    lhs = read_dataset(args.lhs)
    edge_all = read_dataset(args.boundary, part="test") or read_dataset(args.boundary)
    held = lhs.heldout_mask(0.2, 0)
    lhs_train = lhs.subset(~held)
    order = hash_order(edge_all.sample_id, seed=5)
    n_bt = int(round(args.boundary_test * len(order)))
    is_test = np.isin(np.arange(len(order)), order[:n_bt])
    edge_test, edge_pool = edge_all.subset(is_test), edge_all.subset(~is_test)
    lhs_order = hash_order(lhs_train.sample_id, seed=1)
    edge_order = hash_order(edge_pool.sample_id, seed=1)
    names = [m for m in args.models.split(",") if m]
    rows = []
    for n in [int(s) for s in args.sizes.split(",")]:
        for share in [float(s) for s in args.shares.split(",")]:
            n_b = int(round(share * n))
            n_l = min(int(round(0.8 * (n - n_b))), len(lhs_order))
            n_b = min(n_b, len(edge_order))
            parts = [lhs_train.subset(np.isin(np.arange(len(lhs_order)), lhs_order[:n_l]))]
            if n_b:
                parts.append(edge_pool.subset(np.isin(np.arange(len(edge_order)),
                                                      edge_order[:n_b])))
            parts.append(lhs.subset(held))
            ds = Dataset(pd.concat([p.X for p in parts], ignore_index=True),
                         pd.concat([p.Y for p in parts], ignore_index=True),
                         pd.concat([p.sample_id for p in parts], ignore_index=True),
                         lhs.space, args.lhs, 0, 0)
            test_mask = np.zeros(len(ds.X), bool)
            test_mask[-len(parts[-1].X):] = True
            data = Data(ds, {}, test_mask, "", edge_test,
                        calibration_mask(ds.sample_id, test_mask, 0),
                        calibration_mask(edge_test.sample_id, None, 0))
            models = {}
            for name in names:
                m, fit_s = fit_model(name, {}, 0, data.train.X, data.train.Y, ds.space)
                calibrate_interval(m, data)
                models[name] = m
                print(f"N {n} share {share}: {name} fitted on {len(data.train.X)} "
                      f"({n_l} LHS + {n_b} boundary) in {fit_s:.0f} s", flush=True)
            champ, _ = compose_champion(models, data)
            models["champion"] = champ
            for name, m in models.items():
                for where, d in (("interior", data.test), ("boundary", data.boundary_test)):
                    P = m.predict(d.X, return_std=m.supports_std)
                    t = score_frame(name, d.Y, P).assign(set=where, N=n, share=share,
                                                         n_train=len(data.train.X))
                    if name == "champion":
                        t["chosen"] = t["ctq"].map(champ.choice)
                    rows.append(t)
            out = pd.concat(rows, ignore_index=True)
            os.makedirs(args.out, exist_ok=True)
            out.to_csv(os.path.join(args.out, "boundary_share.csv"), index=False)
            show = out[(out.N == n) & (out.share == share)]
            piv = show.pivot_table(index=["model", "ctq"], columns="set",
                                   values=["r2", "max_error", "coverage95"], sort=False)
            print(piv.round(4).to_string(), flush=True)
    plot(out, os.path.join(args.out, "boundary_share.png"))
    return 0


def plot(t: pd.DataFrame, path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ctqs = list(dict.fromkeys(t.ctq))
    champ = t[t.model == "champion"]
    fig, axes = plt.subplots(1, len(ctqs), figsize=(4 * len(ctqs), 3.6), sharey=False)
    for ax, c in zip(axes, ctqs):
        for (share, where), g in champ[champ.ctq == c].groupby(["share", "set"]):
            g = g.sort_values("N")
            ax.plot(g.N, np.maximum(1 - g.r2, 1e-6), marker="o",
                    ls="-" if where == "boundary" else "--",
                    label=f"share {share:g}, {where}")
        ax.set_yscale("log")
        ax.set_title(c, fontsize=9)
        ax.set_xlabel("generated designs N")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("1 - R^2 (per-CTQ champion)")
    axes[-1].legend(fontsize=7)
    fig.suptitle("Interior (dashed) and boundary (solid) error against data-set size")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
