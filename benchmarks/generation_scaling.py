"""Data-set generation throughput with 1 and 2 Dask workers, and the scaling efficiency.

Labels the same N designs (same space, seed and batch) once per worker count through
``dataset.generate.generate`` on a local cluster, after each worker has run one warm-up
design (numba loads its compiled kernels from the disk cache on the first call), and
reports designs per minute and per hour and the efficiency rate(w) / (w * rate(1)).
With ``--repeat R`` the worker counts are measured R times, interleaved, and the best
rate of each is kept (other processes on the machine only ever lower a rate). The
load average around each measurement, the workers' CPU seconds per design and their
utilisation (CPU time / (workers x wall time)) are printed too: a utilisation well below
100% with an unchanged CPU cost per design means other processes took the cores.

    .venv/bin/python benchmarks/generation_scaling.py [--n 24] [--workers 1 2] [--repeat 1]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dataset.cluster import dask_client  # noqa: E402
from dataset.generate import generate  # noqa: E402
from dataset.label import warm_up  # noqa: E402


def cpu_seconds() -> float:
    """CPU time (user + system) of this worker process so far."""
    import resource
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def measure(n_designs: int, workers: int, seed: int) -> dict:
    with dask_client(n_workers=workers) as client:
        warm = client.run(warm_up)
        with tempfile.TemporaryDirectory(prefix="hst-bench-") as tmp:
            load0 = os.getloadavg()[0]
            cpu0 = client.run(cpu_seconds)
            t0 = time.perf_counter()
            r = generate(Path(tmp) / "ds", n_designs, seed=seed, batch_size=n_designs,
                         client=client, progress=False)
            elapsed = time.perf_counter() - t0
            cpu1 = client.run(cpu_seconds)
            load1 = os.getloadavg()[0]
    cpu = sum(cpu1[a] - cpu0[a] for a in cpu1 if a in cpu0)
    return {"workers": workers, "designs": r.evaluated, "failed": r.failed,
            "elapsed_s": elapsed, "designs_per_min": 60.0 * r.evaluated / elapsed,
            "designs_per_hour": 3600.0 * r.evaluated / elapsed,
            "worker_cpu_s": cpu, "cpu_s_per_design": cpu / max(r.evaluated, 1),
            "worker_utilisation": cpu / (workers * elapsed),
            "warm_up_s": max(warm.values()), "load_avg_1min": [load0, load1]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=24, help="designs labelled per worker count")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2],
                    help="worker counts to measure (the first is the reference)")
    ap.add_argument("--seed", type=int, default=2024, help="seed of the designs")
    ap.add_argument("--repeat", type=int, default=1,
                    help="measurements per worker count, interleaved; the best is kept")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = ap.parse_args(argv)
    if args.n < 1 or min(args.workers) < 1 or args.repeat < 1:
        ap.error(f"--n = {args.n}, --workers = {args.workers} and --repeat = {args.repeat} "
                 "must be >= 1")
    print(f"generation scaling: {args.n} designs per run, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f}")
    header = (f"{'workers':>7} {'designs':>7} {'failed':>6} {'time s':>7} {'designs/min':>11} "
              f"{'designs/h':>9} {'efficiency':>10} {'cpu s/design':>12} {'worker cpu':>10} "
              f"{'load avg':>11}")
    runs = []
    print("measurements:\n" + header)
    for _ in range(args.repeat):
        for w in args.workers:
            runs.append(measure(args.n, w, args.seed))
            show(runs[-1])
    best = [max((r for r in runs if r["workers"] == w), key=lambda r: r["designs_per_min"])
            for w in args.workers]
    ref = best[0]
    print(f"best of {args.repeat}:\n" + header)
    for r in best:
        r["efficiency"] = (r["designs_per_min"] / (r["workers"] / ref["workers"])
                           / ref["designs_per_min"])
        show(r)
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": runs, "best": best}, indent=2) + "\n")
    return 0


def show(r: dict) -> None:
    eff = f"{r['efficiency']:.1%}" if "efficiency" in r else "-"
    print(f"{r['workers']:>7} {r['designs']:>7} {r['failed']:>6} {r['elapsed_s']:>7.1f} "
          f"{r['designs_per_min']:>11.2f} {r['designs_per_hour']:>9.0f} {eff:>10} "
          f"{r['cpu_s_per_design']:>12.2f} {r['worker_utilisation']:>10.0%} "
          f"{r['load_avg_1min'][0]:>5.2f}-{r['load_avg_1min'][1]:.2f}")


if __name__ == "__main__":
    sys.exit(main())
