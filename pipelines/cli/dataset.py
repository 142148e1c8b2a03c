"""``hst dataset generate|status|repair|show|repeat``: make, inspect, repair and summarise a
data set and measure how repeatable its labels are. Each command calls one function of
``dataset`` and prints what it returns; ``options_named`` reports the library's
``ParameterError`` under the flag the user typed."""
from __future__ import annotations

import argparse
import contextlib
import functools
import logging
import sys
from pathlib import Path

from highfid.specs import ParameterError

from pipelines.cli.main import UsageError, in_flags
from pipelines.cli.options import add_command_group

DEFAULT_DIR = "data_store/dataset"
LOCKED_EXIT = 75
"""Exit code when another run holds the data set (EX_TEMPFAIL: try again later)."""
FLAGS = {"n_workers": "--workers", "n_candidates": "--candidates"}
"""Flags of the library's parameters other than ``--<name-with-hyphens>``."""


def add_dataset_commands(sub) -> None:
    ds = add_command_group(sub, "dataset", help="Latin-hypercube data sets of high-fidelity CTQs",
                           description="Generate, inspect and summarise data sets of "
                           "high-fidelity CTQ runs (one Parquet file per batch + manifest).")
    for add in (add_generate, add_status, add_repair, add_show, add_repeat):
        add(ds)


def add_generate(ds) -> None:
    g = ds.add_parser("generate", help="label designs until the data set has --n of them",
                      description="Bring data set DIR to N designs in all: resume a batch "
                      "left by a killed run, then plan and label new Latin-hypercube "
                      "batches on Dask, then the boundary test set (its share of the N). "
                      "Failed designs are recorded, never fatal.")
    add_dir(g)
    g.add_argument("--n", type=int, default=20, metavar="N",
                   help="designs the data set should hold in all (ok + failed), its "
                   "boundary test set among them; a batch in progress is always "
                   "finished (default 20: 16 training and held-out, 4 boundary test)")
    g.add_argument("--space", metavar="FILE", default=None,
                   help="design-space TOML (default: the shipped dataset/space.toml; an "
                   "existing data set keeps its own space)")
    g.add_argument("--seed", type=int, default=None, metavar="S",
                   help="seed of a new data set (default 0); an existing data set keeps "
                   "its seed")
    g.add_argument("--batch-size", type=int, default=None, metavar="B",
                   help="designs per batch file (default 16, or the data set's)")
    add_cluster(g)
    add_generate_options(g)
    add_progress(g)
    g.set_defaults(func=cmd_generate)


def add_generate_options(g) -> None:
    """The design timeout, the boundary shares, the formulation and ``--adaptive`` of
    ``generate``."""
    g.add_argument("--design-timeout", type=float, default=None, metavar="S",
                   help="wall-clock limit of one design [s]: a design that runs longer is "
                   "recorded failed (timeout), its worker process restarted, the batch goes "
                   "on (default: --timeout-factor times the typical design time measured "
                   "in the run: a warm-up design on every worker, then the median of the "
                   "running batch; 0: no limit)")
    g.add_argument("--timeout-factor", type=float, default=None, metavar="F",
                   help="the default design timeout as a multiple of the typical design "
                   "time measured in the run (default 20, dataset.generate.TIMEOUT_FACTOR; "
                   "2-1000)")
    g.add_argument("--boundary-share", type=float, default=None, metavar="S",
                   help="share of each space-filling batch placed on the faces, edges and "
                   "corners of the space (default 0.25 for a new data set, "
                   "dataset.generate.BOUNDARY_SHARE; 0 to below 1; kept in the manifest)")
    g.add_argument("--boundary-test", type=float, default=None, metavar="F",
                   help="share of the N designs that form the boundary test set (designs "
                   "on the faces and corners, never trained on; default 0.2 for a new data "
                   "set, dataset.generate.BOUNDARY_TEST_SHARE; 0: none; 0 to below 1; kept "
                   "in the manifest)")
    g.add_argument("--formulation", default=None, metavar="NAME",
                   help="formulation of the CTQ runs of a new data set (highfid/"
                   "formulation.py: reference, the default, trimmed or fast; kept in the "
                   "manifest); an existing data set keeps its own")
    g.add_argument("--adaptive", metavar="MODEL", default=None,
                   help="choose the new batches where this model is least sure (a model "
                   "directory of `hst train`, or champion, @ALIAS, VERSION, models:/...); "
                   "the data set must exist (space-filling batches first)")
    g.add_argument("--candidates", type=int, default=None, metavar="K",
                   help="with --adaptive: quasi-random candidates scored per batch "
                   "(default 20000)")
    g.add_argument("--tracking-uri", metavar="URI", help="with --adaptive and a registry "
                   "reference: the MLflow store (default $MLFLOW_TRACKING_URI, else "
                   "sqlite:///<cwd>/mlruns.db)")


def add_status(ds) -> None:
    s = ds.add_parser("status", help="counts, failures by reason, batches and coverage",
                      description="Counts, failures by reason, batches, the batch in "
                      "progress, the lock holder and the coverage of the design space.")
    add_dir(s)
    s.add_argument("--json", action="store_true", help="print the status as JSON")
    s.set_defaults(func=cmd_status)


def add_repair(ds) -> None:
    f = ds.add_parser("repair", help="re-label the designs of damaged or missing batch files",
                      description="Check every batch file against the manifest (present, "
                      "its SHA-256, readable) and re-label exactly the designs of each bad "
                      "one, drawn again from its batch seed, on the data set's pinned base "
                      "parameters and solver settings. Exit 0 when nothing needed repair.")
    add_dir(f)
    add_cluster(f)
    add_progress(f)
    f.set_defaults(func=cmd_repair)


def add_show(ds) -> None:
    w = ds.add_parser("show", help="pandas summary of the data set (and a pair plot)",
                      description="pandas describe() of the design parameters and CTQs; "
                      "--plot writes a pair plot of the designs coloured by a CTQ.")
    add_dir(w)
    w.add_argument("--status", choices=("ok", "failed", "all"), default="ok",
                   help="rows to summarise (default ok)")
    w.add_argument("--plot", nargs="?", const="", default=None, metavar="PNG",
                   help="write a pair plot of the designs (default file DIR/pairplot.png)")
    w.add_argument("--color", default="starting_torque_nm", metavar="CTQ",
                   help="CTQ that colours the pair plot (default starting_torque_nm)")
    w.add_argument("--params", default=None, metavar="A,B,...",
                   help="comma-separated design parameters of the pair plot (default all)")
    w.set_defaults(func=cmd_show)


def add_repeat(ds) -> None:
    r = ds.add_parser("repeat", help="re-label random designs under perturbations that must "
                      "not move a CTQ: label noise and the R^2 ceiling of every CTQ",
                      description="Re-run N random ok designs of DIR under each perturbation "
                      "(step: the step and the local-error tolerances divided by --tighten; "
                      "smoothing: every smoothing scale divided by --tighten; load600 / "
                      "load1500: the loaded phase before the destroke at 600 / 1500 psi, "
                      "neutral pressures only; reference: the reference formulation of the "
                      "CTQ runs, highfid/formulation.py) and print, per perturbation and CTQ, the "
                      "label noise (rms difference / sqrt 2), the data set's spread, the "
                      "share of designs within 0.2 and 0.5 (psi) and the R^2 ceiling "
                      "1 - noise^2 / spread^2 that no surrogate can beat (dataset/repeat.py).")
    add_dir(r)
    r.add_argument("--n", type=int, default=40, metavar="N",
                   help="designs to re-run (default 40)")
    r.add_argument("--tighten", type=float, default=2.0, metavar="F",
                   help="divide the step and tolerances, or the smoothing scales, by F >= 1 "
                   "(default 2)")
    r.add_argument("--perturb", default="all", metavar="P,...",
                   help="comma-separated perturbations: step, smoothing, load600, load1500, "
                   "reference or all (default all)")
    r.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed of the choice of designs (default 0)")
    r.add_argument("--out", metavar="CSV", default=None,
                   help="also write the pairs (design, stored and re-run CTQs) here")
    add_cluster(r)
    r.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar (default: on when stderr is a terminal)")
    r.set_defaults(func=cmd_repeat)


def add_dir(p) -> None:
    p.add_argument("--dir", default=DEFAULT_DIR, metavar="DIR",
                   help=f"data-set directory (default {DEFAULT_DIR})")


def add_cluster(p) -> None:
    """``--workers`` (a local Dask cluster) and ``--scheduler`` (an existing one)."""
    p.add_argument("--workers", type=int, default=None, metavar="W",
                   help="worker processes of the local Dask cluster (default: one per "
                   "core); ignored with --scheduler")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="use the Dask cluster of this scheduler instead of a local one")


def add_progress(p) -> None:
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar with designs done, failures and ETA (default: on "
                   "when stderr is a terminal)")
    p.add_argument("-q", "--quiet", action="store_true", help="log warnings only")


def check_scheduler(address: str | None) -> None:
    """``--scheduler`` a scheduler's address (``dataset.cluster.check_scheduler_address``)."""
    from dataset.cluster import check_scheduler_address
    with options_named():
        check_scheduler_address(address)


def setup_logging(quiet: bool) -> None:
    logging.basicConfig(level=logging.WARNING if quiet else logging.INFO,
                        format="%(asctime)s %(levelname)s %(message)s", stream=sys.stderr)


@contextlib.contextmanager
def options_named():
    """Report a library ``ParameterError`` under the flag the user typed (exit 2)."""
    try:
        yield
    except ParameterError as exc:
        raise UsageError(in_flags(exc, flags=FLAGS)) from None


def exits_when_locked(command):
    """``command`` returning LOCKED_EXIT, with the holder named, when another run holds
    the data set (``dataset.store.LockedError``)."""
    @functools.wraps(command)
    def run(args) -> int:
        from dataset import store
        try:
            return command(args)
        except store.LockedError as exc:
            print(f"hst: error: {exc}", file=sys.stderr)
            return LOCKED_EXIT
    return run


@exits_when_locked
def cmd_generate(args) -> int:
    from dataset.generate import generate, project_boundary
    from dataset.space import DesignSpace

    check_generate_request(args)
    space = DesignSpace.load(args.space) if args.space else None
    planner = adaptive_planner_of(args) if args.adaptive else None
    setup_logging(args.quiet)
    with options_named():
        r = generate(args.dir, args.n, space=space, seed=args.seed,
                     batch_size=args.batch_size, scheduler=args.scheduler,
                     n_workers=args.workers, progress=args.progress,
                     design_timeout=args.design_timeout, planner=planner,
                     formulation=args.formulation,
                     **project_boundary(args.dir, args.boundary_share, args.boundary_test),
                     **({} if args.timeout_factor is None else
                        {"timeout_factor": args.timeout_factor}))
    print_generation(args.dir, r)
    return 0


def check_generate_request(args) -> None:
    """The flags of ``generate`` that only the command line can get wrong."""
    check_scheduler(args.scheduler)
    if Path(args.dir).exists() and not Path(args.dir).is_dir():
        raise ValueError(f"--dir = {args.dir}: a file is there, not a data-set directory")
    if args.adaptive and args.space:
        raise ValueError("--adaptive adds to an existing data set, which keeps its space; "
                         "leave out --space")


def print_generation(directory: str, r) -> None:
    """What a generation run did (``GenerateResult``) and the data set it left."""
    print(f"data set {directory}: {r.n_designs + r.n_boundary_test} designs in all in "
          f"{r.n_batches} batches; this run evaluated {r.evaluated} ({r.failed} "
          f"failed) in {r.wall_s:.1f} s")
    print(f"  training and held-out: {r.n_designs} ({r.n_ok} ok, {r.n_failed} failed)")
    print(f"  boundary test set:     {r.n_boundary_test} "
          f"({r.n_boundary_test - r.n_boundary_test_failed} ok) on the faces and corners, "
          f"never trained on: {r.test_share:.0%} of the designs")


def adaptive_planner_of(args):
    """The planner of ``--adaptive`` (checked before any work starts)."""
    from dataset import store
    from dataset.adaptive import CANDIDATES

    from pipelines.jobs.adaptive import adaptive_planner
    if args.candidates is not None and not 1 <= args.candidates <= 2**22:
        raise ValueError(f"--candidates = {args.candidates} is out of range [1, {2**22}]")
    manifest = store.read_manifest(args.dir) if store.manifest_path(args.dir).exists() \
        else None
    if manifest is None or manifest["n_designs"] < 2:
        raise ValueError(f"--adaptive: data set {args.dir} has no designs yet; an adaptive "
                         "batch goes where a model trained on it is unsure: generate "
                         "space-filling batches and train a model first")
    return adaptive_planner(args.dir, args.adaptive, args.tracking_uri,
                            args.candidates or CANDIDATES, space_filling=0, manifest=manifest)


@exits_when_locked
def cmd_repair(args) -> int:
    from dataset.generate import repair

    check_scheduler(args.scheduler)
    require_dataset(args.dir)
    setup_logging(args.quiet)
    with options_named():
        fixed = repair(args.dir, scheduler=args.scheduler, n_workers=args.workers,
                       progress=args.progress)
    return print_repair(args.dir, fixed)


def require_dataset(directory: str) -> None:
    """ValueError naming ``--dir`` when ``directory`` holds no data set."""
    from dataset import store
    if not store.manifest_path(directory).exists():
        raise ValueError(f"--dir = {directory!r}: no data set there (no {store.MANIFEST})")


def print_repair(directory: str, fixed: list[dict]) -> int:
    """The batches ``repair`` re-labelled; exit 1 when a batch file is still damaged."""
    from dataset import store
    if not fixed:
        print(f"data set {directory}: every batch file is whole; nothing to repair")
        return 0
    for p in fixed:
        print(f"repaired batch {p['batch']:05d} ({p['problem']}): {p['file']}")
    left = [p for p in store.verify(directory) if p["problem"] != "unlisted"]
    if left:
        print("hst: error: still damaged: " + "; ".join(f"{p['file']} ({p['problem']})"
                                                       for p in left), file=sys.stderr)
        return 1
    return 0


def cmd_status(args) -> int:
    import json

    from dataset import store
    s = store.summary(args.dir)
    if args.json:
        print(json.dumps(s, indent=2))
        return 1 if s["problems"] else 0
    print_counts(s)
    print_batches(s)
    print_coverage(s)
    return print_problems(s, args.dir)


def print_counts(s: dict) -> None:
    """The status's first lines: space, designs, the batch in progress, the boundary
    designs, the lock and the failures by reason."""
    from dataset.generate import boundary_test_share
    print(f"data set {s['directory']}: space {s['space_name']} ({s['n_parameters']} "
          f"parameters, hash {s['space_hash']}), seed {s['seed']}")
    print(f"designs: {s['n_designs'] + s['n_boundary_test']} in all in {s['n_batches']} "
          f"batches: {s['n_designs']} training and held-out ({s['n_ok']} ok, "
          f"{s['n_failed']} failed), {s['n_boundary_test']} boundary test; duplicate "
          f"sample ids: {s['duplicates']}")
    for w in s["in_progress"]:
        print(f"in progress: batch {w['batch']:05d}, {w['journalled']}/{w['planned']} designs "
              "journalled (the next generate resumes it)")
    if s.get("boundary"):
        b = s["boundary"]
        print(f"boundary: {b['train_share']:.0%} of each space-filling batch on the faces and "
              f"corners; test set {s['n_boundary_test']} designs ({s['n_boundary_test_ok']} "
              f"ok; target {boundary_test_share(b):.0%} of the designs in all); rule: {b['rule']}")
    print(f"lock: {s['lock'] or 'free'}")
    if s["failures_by_reason"]:
        print("failures by reason:")
        for reason, k in s["failures_by_reason"].items():
            print(f"  {k:5d}  {reason}")


def print_batches(s: dict) -> None:
    """The status's table of batches."""
    from dataset.sample import sampling_of
    if not s["batches"]:
        return
    print("batches:        n    ok  failed  CD-discrepancy  min-distance  finished"
          "                   sampling")
    for b in s["batches"]:
        md = b.get("min_distance")
        print(f"  {b['file']:<18}{b['n']:>3}{b['n_ok']:>6}{b['n_failed']:>8}"
              f"{b.get('discrepancy_cd') or float('nan'):>16.4g}"
              f"{md if md is not None else float('nan'):>14.3g}  {b.get('finished', '')}"
              f"  {sampling_of(b)}")


def print_coverage(s: dict) -> None:
    """The status's coverage of the design space."""
    if not s["coverage"]:
        return
    md = s["all_min_distance"]
    print(f"coverage of the space by all {s['n_designs']} designs: CD discrepancy "
          f"{s['all_discrepancy_cd']:.4g}, min distance "
          f"{md if md is not None else float('nan'):.3g} (unit cube)")
    print(f"  {'parameter':<24}{'lo':>11}{'hi':>11}{'min':>11}{'max':>11}  bins filled")
    for c in s["coverage"]:
        print(f"  {c['name']:<24}{c['lo']:>11.4g}{c['hi']:>11.4g}{c['min']:>11.4g}"
              f"{c['max']:>11.4g}  {c['bins_filled']}/{c['bins']}")


def print_problems(s: dict, directory: str) -> int:
    """The status's damaged batch files (exit 1), or that all are whole (exit 0)."""
    if s["problems"]:
        print("PROBLEMS (the rows of missing, damaged or unreadable batches are left out above):")
        for p in s["problems"]:
            print(f"  batch {p['batch']:05d}  {p['problem']}: {p['file']}")
        print(f"run `hst dataset repair --dir {directory}` to re-label their designs")
        return 1
    print("batch files: all present and whole (SHA-256 as in the manifest)")
    return 0


def cmd_repeat(args) -> int:
    from tqdm import tqdm

    from dataset import repeat

    check_scheduler(args.scheduler)
    require_dataset(args.dir)
    show = sys.stderr.isatty() if args.progress is None else args.progress
    kinds = tuple(repeat.PERTURBATIONS) if args.perturb.strip() == "all" else tuple(
        k.strip() for k in args.perturb.split(",") if k.strip())
    with options_named(), tqdm(total=args.n * len(kinds), desc="re-run", unit="run",
                               disable=not show) as bar:
        run = repeat.repeat_labels(args.dir, n=args.n, tighten=args.tighten, seed=args.seed,
                                   workers=args.workers, scheduler=args.scheduler,
                                   progress=bar.update, perturbations=kinds)
    print(f"data set {args.dir}: {args.n} designs re-run (seed {args.seed}) under "
          f"{', '.join(kinds)}; {int((run.pairs['status_tight'] != 'ok').sum())} of "
          f"{len(run.pairs)} runs failed")
    print(repeat.format_summary(run.rows, args.tighten))
    if args.out:
        run.pairs.to_csv(args.out, index=False)
        print(f"pairs: {args.out}")
    return 0


def cmd_show(args) -> int:
    import pandas as pd

    from dataset import store
    from highfid import CTQ_NAMES

    m = store.read_manifest(args.dir)
    names = [p["name"] for p in m["space"]]
    plot_names = check_show_request(args, names)
    df = store.load_dataset(args.dir, status=args.status)
    print(f"data set {args.dir}: {len(df)} rows with status {args.status}")
    cols = names + list(CTQ_NAMES) + ["wall_s"]
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(df[cols].describe().T.to_string() if len(df) else "(no rows)")
    if args.plot is not None:
        out = Path(args.plot) if args.plot else Path(args.dir) / "pairplot.png"
        pair_plot(store.load_dataset(args.dir, status=None), plot_names, args.color, out)
        print(f"pair plot: {out}")
    return 0


def check_show_request(args, names: list[str]) -> list[str]:
    """The parameters of the pair plot (``--params``, default all); ``--color`` a CTQ."""
    from highfid import CTQ_NAMES
    plot_names = names
    if args.params:
        plot_names = [s.strip() for s in args.params.split(",") if s.strip()]
        bad = [s for s in plot_names if s not in names]
        if bad:
            raise ValueError(f"--params: {', '.join(bad)} not in the design space "
                             f"(choices: {', '.join(names)})")
    if args.color not in CTQ_NAMES:
        raise ValueError(f"--color = {args.color!r} is not a CTQ (choices: "
                         f"{', '.join(CTQ_NAMES)})")
    return plot_names


def pair_plot(df, names: list[str], color: str, out: Path) -> None:
    """Scatter of every pair of design parameters, ok designs coloured by ``color``,
    failed designs as grey crosses; histograms on the diagonal."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = df[df["status"] == "ok"]
    bad = df[df["status"] == "failed"]
    k = len(names)
    size = max(1.6 * k, 4.0)
    fig, axes = plt.subplots(k, k, figsize=(size, size), squeeze=False)
    sc = None
    for i, yi in enumerate(names):
        for j, xj in enumerate(names):
            ax = axes[i][j]
            if i == j:
                ax.hist([ok[xj], bad[xj]], bins=10, stacked=True, color=["C0", "0.7"])
            else:
                ax.scatter(bad[xj], bad[yi], marker="x", s=10, c="0.6", linewidths=0.8)
                sc = ax.scatter(ok[xj], ok[yi], c=ok[color], s=12, cmap="viridis")
            ax.tick_params(labelsize=5)
            if i == k - 1:
                ax.set_xlabel(xj, fontsize=6)
            if j == 0:
                ax.set_ylabel(yi, fontsize=6)
    if sc is not None and len(ok):
        fig.colorbar(sc, ax=axes, shrink=0.6, label=color)
    fig.suptitle(f"{len(ok)} ok designs coloured by {color}; {len(bad)} failed (grey x)")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
