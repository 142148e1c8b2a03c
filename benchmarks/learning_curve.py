"""Learning curves on a large data set: R^2 inside and on the boundary, and the training
CPU, against the number of training designs, for every model and the peer.

    python benchmarks/learning_curve.py --dataset DIR [--models rom,mlp,gp,hybrid,...]
        [--sizes 100,200,400,800,1600] [--out out/learning_curve] [--test DIR2]

The split is ``hst train``'s (``pipelines.jobs.evaluation.load_data``: the held-out 20 %
inside, the data set's boundary test set); the training subsets are nested (the first k
training designs in one hash order, ``pipelines.jobs.learning``), so a point moves only
because the model saw more designs. Every model is fitted with its class defaults (what
``hst train`` fits). Writes ``learning_curve.csv`` (``pipelines.jobs.learning.COLUMNS``)
and ``learning_curve.png`` (the accuracy report's figure) into ``--out`` and prints R^2
per model, size and set. The CPU column is the process CPU of each fit, so the curves of
two models drawn from one run compare as ratios; no wall time is printed.

``--test DIR2`` scores every fit on a second data set of the same design space instead
of DIR's test sets: all of DIR2's designs (interior) and its boundary test set; every
design of DIR is then a training design. A large pool generated for training alone
(``--boundary-test 0``) is so judged on designs that no choice saw.
"""
import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default=os.environ.get("HST_DATASET"))
    ap.add_argument("--models", default="rom,mlp,gp,hybrid,mlp_physics,peer_sklearn_gp")
    ap.add_argument("--sizes", default="100,200,400,800,1600",
                    help="training-set sizes in designs (a size above the training designs "
                    "is left out)")
    ap.add_argument("--out", default="out/learning_curve")
    ap.add_argument("--test", metavar="DIR2",
                    help="score on this data set (all its designs, and its boundary test "
                    "set) instead of DIR's test sets; the design spaces must agree")
    args = ap.parse_args(argv)
    if not args.dataset:
        print("no data set: pass --dataset DIR (or set HST_DATASET); nothing to measure")
        return 0
    import pandas as pd
    from tqdm import tqdm

    from pipelines.jobs.evaluation import load_data
    from pipelines.jobs.learning import learning_curve
    from pipelines.reports.learning import learning_plot
    from surrogate.registry import make_model

    data = load_data(args.dataset)
    if args.test:
        data = scored_on(data, load_data(args.test), args.test)
    sizes = [int(s) for s in args.sizes.split(",")]
    names = args.models.split(",")
    bar = tqdm(total=len(names) * len(sizes), desc="learning curve", unit="fit")
    rows = []
    for name in names:
        model = make_model(name)
        rows.append(learning_curve(name, model, data, sizes=sizes,
                                   progress=lambda n, k: bar.update(1)))
    bar.close()
    table = pd.concat(rows, ignore_index=True)
    os.makedirs(args.out, exist_ok=True)
    table.to_csv(os.path.join(args.out, "learning_curve.csv"), index=False)
    learning_plot(table, names, Path(args.out) / "learning_curve.png",
                  title=f"learning curves on {os.path.basename(os.path.abspath(args.dataset))}")
    pivot = table.pivot_table(index=["model", "n_train"], columns=["set", "ctq"], values="r2")
    print(f"{args.dataset}: {len(data.train.X)} training designs; interior test "
          f"{len(data.test.X)}, boundary test "
          f"{0 if data.boundary_test is None else len(data.boundary_test.X)}; R^2:")
    print(pivot.round(4).to_string())
    cpu = table.drop_duplicates(["model", "n_train"]).pivot(index="n_train", columns="model",
                                                            values="cpu_s")
    print("training CPU relative to the reduced model's at each size (one run):")
    print((cpu.div(cpu["rom"], axis=0) if "rom" in cpu else cpu).round(1).to_string())
    print(f"wrote {args.out}/learning_curve.csv and learning_curve.png")
    return 0


def scored_on(data, other, name):
    """Every design of ``data`` (none held out) as the training designs, ``other``'s as
    the test sets (interior: all of them; boundary: its boundary test set); SystemExit
    where the spaces differ."""
    from types import SimpleNamespace
    if other.manifest.get("space_hash") != data.manifest.get("space_hash"):
        raise SystemExit(f"--test {name}: its design space differs from the training "
                         "data set's")
    return SimpleNamespace(train=data.ds, test=other.ds, boundary_test=other.boundary,
                           ds=data.ds)


if __name__ == "__main__":
    sys.exit(main())
