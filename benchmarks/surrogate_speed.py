"""Designs per second of every trained CTQ model, batched and single, on one core.

    python benchmarks/surrogate_speed.py [--models MODELDIR] [--dataset DIR] [--n 100000]

MODELDIR is what ``hst train`` wrote (default ``models``). Batched: one ``predict`` on
``--n`` random designs inside the trained space (the ROM on ``--n-rom``, its cost is
linear in n); single: the median of 200 one-row ``predict`` calls, validation included.
The speed-up is over the full model's time per design: the median ``wall_s`` of
DIR's rows when ``--dataset`` is given, else one timed ``highfid.evaluate_ctqs``.
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def full_model_seconds(dataset):
    if dataset:
        from pipelines.jobs.evaluation import read_dataset
        ds = read_dataset(dataset)
        if ds.wall_s is not None and len(ds.wall_s):
            return float(ds.wall_s.median()), f"median wall_s of {len(ds.wall_s)} rows of {dataset}"
    import highfid
    highfid.evaluate_ctqs(highfid.Params.nominal())          # compile / warm caches
    t0 = time.perf_counter()
    highfid.evaluate_ctqs(highfid.Params.nominal())
    return time.perf_counter() - t0, "one timed highfid.evaluate_ctqs (nominal design)"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default="models")
    ap.add_argument("--dataset", default=None)
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--n-rom", type=int, default=2_000)
    ap.add_argument("--single", type=int, default=200)
    args = ap.parse_args(argv)
    import torch
    torch.set_num_threads(1)
    from pipelines.jobs.evaluation import uniform_designs
    from surrogate.registry import MODEL_NAMES, load_model
    present = [n for n in MODEL_NAMES if os.path.isfile(os.path.join(args.models, n, "model.json"))]
    if not present:
        print(f"no trained models in {args.models!r}: run `hst train --dataset DIR --out "
              f"{args.models}` first; nothing to measure")
        return 0
    t_full, how = full_model_seconds(args.dataset)
    print(f"full model: {t_full:.3f} s per design ({how})")
    print(f"{'model':<8} {'batch n':>8} {'designs/s':>12} {'single [us]':>12} "
          f"{'speed-up batched':>17} {'speed-up single':>16}")
    for name in present:
        model = load_model(os.path.join(args.models, name))
        n = args.n_rom if name in ("rom", "hybrid") else args.n
        X = uniform_designs(model.space_, n)
        model.predict(X.iloc[:10])
        t0 = time.perf_counter()
        model.predict(X)
        rate = n / (time.perf_counter() - t0)
        times = []
        for i in range(args.single):
            row = X.iloc[i % n:i % n + 1]
            t0 = time.perf_counter()
            model.predict(row)
            times.append(time.perf_counter() - t0)
        single = float(np.median(times))
        print(f"{name:<8} {n:>8d} {rate:>12.4g} {single * 1e6:>12.1f} "
              f"{rate * t_full:>17.3g} {t_full / single:>16.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
