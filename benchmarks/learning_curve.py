"""Held-out error against training-set size for every model, with a plot.

    python benchmarks/learning_curve.py --dataset DIR [--models rom,mlp,gp,hybrid]
        [--sizes 100,200,400,800 | --fractions 0.25,0.5,0.75,1] [--out out/learning_curve]

The held-out 20% is the split of ``hst train`` (``Dataset.heldout_mask``, seed 0);
the training subsets are nested (the first k training designs in a second hash order),
so a point moves only because the model saw more data. Writes ``learning_curve.csv``
(model, n_train, ctq, r2, rmse, max_error) and ``learning_curve.png`` (1 - R^2 per CTQ,
log scale) into ``--out``.
"""
import argparse
import os
import sys

import numpy as np
import pandas as pd


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default=os.environ.get("HST_DATASET"))
    ap.add_argument("--models", default="rom,mlp,gp,hybrid")
    ap.add_argument("--fractions", default="0.25,0.5,0.75,1",
                    help="training-set sizes as fractions of the training designs")
    ap.add_argument("--sizes", default=None,
                    help="training-set sizes in designs, e.g. 100,200,400,800 (instead of "
                    "--fractions; a size above the training designs is dropped)")
    ap.add_argument("--test-fraction", type=float, default=0.2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/learning_curve")
    args = ap.parse_args(argv)
    if not args.dataset:
        print("no data set: pass --dataset DIR (or set HST_DATASET); nothing to measure")
        return 0
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from tqdm import tqdm

    from surrogate.data import CTQS, hash_order, load_dataset
    from surrogate.metrics import comparison_table
    from surrogate.registry import make_model

    ds = load_dataset(args.dataset)
    test_mask = ds.heldout_mask(args.test_fraction, seed=0)
    train, test = ds.subset(~test_mask), ds.subset(test_mask)
    order = hash_order(train.sample_id, seed=1)
    if args.sizes:
        sizes = [int(s) for s in args.sizes.split(",") if int(s) <= len(order)]
    else:
        sizes = [max(int(round(float(f) * len(order))), 8) for f in args.fractions.split(",")]
    names = args.models.split(",")
    rows = []
    jobs = [(k, n) for k in sizes for n in names]
    for k, name in tqdm(jobs, desc="learning curve", unit="fit"):
        sub = train.subset(np.isin(np.arange(len(order)), order[:k]))
        model = make_model(name, **({"random_state": args.seed} if name != "rom" else {}))
        model.fit(sub.X, sub.Y, space=ds.space)
        t = comparison_table([model], test.X, test.Y)
        t["n_train"] = k
        rows.append(t)
    table = pd.concat(rows, ignore_index=True)
    os.makedirs(args.out, exist_ok=True)
    table.to_csv(os.path.join(args.out, "learning_curve.csv"), index=False)
    fig, axes = plt.subplots(1, len(CTQS), figsize=(4 * len(CTQS), 3.6), sharex=True)
    for ax, c in zip(axes, CTQS):
        for name in names:
            t = table[(table.model == name) & (table.ctq == c)].sort_values("n_train")
            ax.plot(t.n_train, np.maximum(1 - t.r2, 1e-5), "o-", label=name)
        ax.set_yscale("log")
        ax.set_title(c, fontsize=9)
        ax.set_xlabel("training designs")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("1 - R^2 on held-out designs")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "learning_curve.png"), dpi=110)
    pivot = table.pivot_table(index=["model", "n_train"], columns="ctq", values="r2")
    print(f"held-out designs: {len(test.X)}; R^2:")
    print(pivot.round(4).to_string())
    print(f"wrote {args.out}/learning_curve.csv and learning_curve.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
