"""A tolerance study end to end, as ``hst tolerance``, the explorer and a notebook run it.

``tolerance_study(ToleranceOptions(...))`` reads the tolerance file, loads the model, finds
the design (``queries.design_center``), corrects the model inside the cloud when asked
(``tolerance_local``), analyses the units on the surrogate (``analysis``), allocates a
tolerance (``allocation``), checks it all on the full model (``full_model``: the units, the
most probable failure points, the ranking, the allocated tolerance; the verified units
into the model's data set where the full model contradicts the surrogate, ``infill``),
writes the report (``pipelines.reports.tolerance``) and logs an MLflow run. It returns a
``ToleranceStudy``: the ``Analysis``, the report's paths and the run id.

Options out of their range raise ``options.OptionError`` named in these words (``n``,
``sobol_n``, ``verify``, ...); the command line names them by its flags.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from pipelines.jobs.options import OptionError, count_in_range, share_option
from pipelines.design.tolerance.analysis import N_DEFAULT, Analysis, analyse, samples_frame
from pipelines.design.tolerance.sensitivity import SOBOL_N

DEFAULT_OUT = os.path.join("data_store", "tolerance")
N_MAX = 10_000_000


@dataclass
class ToleranceOptions:
    """What a tolerance study is asked (``hst tolerance``'s flags, in the library's words).

    Parameters
    ----------
    tolerances : str
        The tolerance file (``tolerance_file``).
    model : str
        ``champion``, ``@ALIAS``, a registry version, ``models:/...`` or a models directory.
    tracking_uri : str, optional
        The MLflow store of the registry and of the study's run.
    design : highfid.Params, optional
        The unit's whole design (a design file's); None: the model's nominal.
    values : dict
        Design-parameter values on top of ``design`` (numbers or text).
    n : int
        Units sampled on the surrogate (100 to 10^7; default ``N_DEFAULT``).
    seed : int
        Seed of the units.
    sobol_n : int
        Base samples of the tolerance Sobol indices (a power of two >= 64).
    verify : int
        Units labelled with the full model (0 to ``n``; 0: no full-model check).
    infill : bool
        With ``verify`` and a models directory: the verified units join its data set
        where the full model contradicts the surrogate.
    local_correction : str, optional
        Labelled units in the cloud (an earlier check's ``verify_units``) that correct
        the model there (``tolerance_local``).
    ranking_check : bool
        With ``verify``: rank the tolerances on the full model one at a time.
    allocate : str, optional
        A toleranced field whose widest tolerance meeting ``target`` is sought.
    target : float, optional
        With ``allocate``: the largest share outside spec, in (0, 1).
    ctqs : list of str, optional
        With ``allocate``: the CTQs ``target`` limits (default: every CTQ with a spec).
    samples_out : str, optional
        A ``.parquet`` file for every sampled unit.
    out : str, optional
        The report directory (and the full-model units'); None: no report.
    workers, scheduler, progress
        The full model's labelling: local Dask workers, a cluster's scheduler, bars.
    tracking : bool
        Log the study as an MLflow run of its own.
    """

    tolerances: str
    model: str = "champion"
    tracking_uri: str | None = None
    design: object | None = None
    values: dict = field(default_factory=dict)
    n: int | None = None
    seed: int = 0
    sobol_n: int | None = None
    verify: int = 0
    infill: bool = False
    local_correction: str | None = None
    ranking_check: bool = True
    allocate: str | None = None
    target: float | None = None
    ctqs: list | None = None
    samples_out: str | None = None
    out: str | None = DEFAULT_OUT
    workers: int | None = None
    scheduler: str | None = None
    progress: bool | None = None
    tracking: bool = True

    def __post_init__(self):
        self.n = N_DEFAULT if self.n is None else self.n
        self.sobol_n = SOBOL_N if self.sobol_n is None else self.sobol_n

    def check(self) -> None:
        """Every option's value and the options that go together.

        Raises
        ------
        OptionError
            Naming the option, its value and what is allowed.
        """
        count_in_range("n", self.n, 100, N_MAX, "units")
        if self.sobol_n < 64 or self.sobol_n & (self.sobol_n - 1):
            raise OptionError(f"{{sobol_n}} = {self.sobol_n} must be a power of two >= 64",
                              "sobol_n")
        if not 0 <= self.verify <= self.n:
            raise OptionError(f"{{verify}} = {self.verify} is out of range: 0 to {{n}} "
                              f"({self.n})", "verify", "n")
        if self.workers is not None:
            count_in_range("workers", self.workers, 1, None, "")
        if (self.allocate is None) != (self.target is None):
            raise OptionError("{allocate} FIELD and {target} P go together", "allocate",
                              "target")
        if self.target is not None:
            share_option("target", self.target)
        if self.ctqs and self.allocate is None:
            raise OptionError("{ctqs} goes with {allocate}", "ctqs", "allocate")
        if self.samples_out and not self.samples_out.endswith(".parquet"):
            raise OptionError(f"{{samples_out}} = {self.samples_out}: give a .parquet file",
                              "samples_out")
        if self.verify and not self.out:
            raise OptionError("{verify} needs {out}, the directory of the full-model units",
                              "verify", "out")

    def check_file(self, tf) -> None:
        """The options that name what the tolerance file ``tf`` must hold.

        Raises
        ------
        OptionError
            A CTQ without a spec, an allocated field the file does not tolerance.
        """
        bad = [c for c in self.ctqs or () if c not in tf.specs]
        if bad:
            raise OptionError(f"{{ctqs}} {', '.join(bad)}: no spec in {tf.path} (its [spec] "
                              f"has {', '.join(tf.specs) or 'none'})", "ctqs")
        if self.allocate is not None:
            tf.tolerance(self.allocate)             # a field the file tolerances
            if not tf.specs:
                raise OptionError(f"{{allocate}} needs spec limits: {tf.path} has no [spec]",
                                  "allocate")


@dataclass
class ToleranceStudy:
    """What ``tolerance_study`` found: the analysis with the full model's check, the
    report's paths (None without a report) and the MLflow run (None untracked)."""

    options: ToleranceOptions
    analysis: Analysis
    paths: dict | None = None
    run_id: str | None = None

    def to_dict(self) -> dict:
        """The study as JSON-ready data: the report's JSON, its paths and the run id."""
        from pipelines.reports import tolerance as tolerance_report
        d = tolerance_report.as_json(self.analysis)
        d["report"] = {k: str(v) for k, v in (self.paths or {}).items() if k != "plots"}
        d["mlflow_run_id"] = self.run_id
        return d


def _quiet(line: str) -> None:
    """A ``say`` that says nothing."""


def tolerance_study(opts: ToleranceOptions, say=_quiet) -> ToleranceStudy:
    """Run the tolerance study ``opts`` asks for (see the module docstring).

    Parameters
    ----------
    opts : ToleranceOptions
    say : callable, optional
        Called with a line of what the study does (the local correction it fitted).

    Returns
    -------
    ToleranceStudy

    Raises
    ------
    OptionError
        An option out of its range or at odds with the file or the model.
    ValueError
        A bad tolerance file or design (``tolerance_file.ToleranceFileError``, the
        parameter named).
    """
    from pipelines.design import tolerance_file
    from pipelines.design.infill import models_dir_of
    from pipelines.design.queries import design_center, load
    from pipelines.design.tolerance.allocation import allocate
    from pipelines.design.tolerance.full_model import check_verifiable
    opts.check()
    tf = tolerance_file.read(opts.tolerances)
    opts.check_file(tf)
    lm = load(opts.model, opts.tracking_uri)
    center = design_center(lm, opts.design, opts.values)
    if opts.verify:
        check_verifiable(lm)
    mdir = models_dir_of(opts.model)
    if opts.infill and (not opts.verify or mdir is None):
        raise OptionError("{infill} needs {verify} K and {model} DIR, a models directory "
                          "written by `hst train` (its data set takes the units); {model} "
                          f"is {opts.model!r}", "infill", "verify", "model")
    if opts.local_correction:
        lm = locally_corrected(lm, tf, center, opts.local_correction, opts.seed, say)
    a = analyse(lm, tf, center, n=opts.n, seed=opts.seed, sobol_n=opts.sobol_n)
    if opts.out:
        os.makedirs(opts.out, exist_ok=True)
    if opts.samples_out:
        samples_frame(a).to_parquet(opts.samples_out, index=False)
    if opts.allocate is not None:
        ctqs = opts.ctqs or list(tf.specs)
        a.allocation = allocate(lm, tf, center, opts.allocate, ctqs, opts.target, n=opts.n,
                                seed=opts.seed)
        a.allocation.update(field=opts.allocate, ctqs=ctqs, target=opts.target)
    if opts.verify:
        verify(a, lm, opts, mdir)
    return record(ToleranceStudy(opts, a), opts)


def locally_corrected(lm, tf, center: dict, directory: str, seed: int, say=_quiet):
    """``lm`` corrected inside the cloud by the labelled units in ``directory``
    (``tolerance_local.LocalCorrection``), as a ``queries.Loaded``."""
    from pipelines.design.queries import Loaded
    from pipelines.design.tolerance_local import LocalCorrection, load_units
    lc = LocalCorrection(lm.model, tf, center, load_units(directory), seed=seed)
    say(lc.describe())
    return Loaded(lc, {**lm.info, "ref": f"{lm.label} + local correction"})


def verify(a: Analysis, lm, opts: ToleranceOptions, models_dir: str | None) -> None:
    """The full model's check of ``a`` into it: ``opts.verify`` of its units
    (``a.verify``, with an infill batch where the full model contradicts the surrogate
    and ``opts.infill``), the most probable failure points (``a.near_limit``), the
    one-at-a-time ranking (``a.oat``) and the allocated tolerance (``a.allocation``)."""
    from pipelines.design.tolerance import full_model as FM
    from pipelines.design.tolerance.sampling import units
    from pipelines.design.tolerance.surface import predict
    k, tf, out = opts.verify, a.tf, opts.out
    labels = dict(workers=opts.workers, scheduler=opts.scheduler, progress=opts.progress)
    F = FM.full_model_units(lm, a.X.iloc[:k], os.path.join(out, "verify_units"), **labels)
    Pk, _ = predict(lm.model, a.X.iloc[:k])     # the model itself, not its surface
    a.verify = FM.compare_full(Pk, F, tf.specs)
    a.verify["off"] = FM.surrogate_is_off(a.verify)
    a.verify["frame"], a.verify["pred"] = F, Pk
    if opts.infill and a.verify["off"]:
        from pipelines.design.infill import add_labelled
        from pipelines.tracking.model_dir import read_split
        split = read_split(models_dir)
        a.verify["infill_batch"] = add_labelled(
            split["dataset"], os.path.join(out, "verify_units"),
            {"purpose": "tolerance verify", "tolerance_file": os.path.abspath(tf.path),
             "design": a.center, "seed": opts.seed, "why": a.verify["off"]})
    if a.small:
        a.near_limit = FM.check_near_limit(lm, a, os.path.join(out, "near_limit_units"),
                                           models_dir=models_dir, **labels)
    if opts.ranking_check:
        a.oat = FM.one_at_a_time(lm, tf, a.center, workers=opts.workers,
                                 directory=os.path.join(out, "ranking_units"))
    if a.allocation and a.allocation.get("feasible"):
        X2 = units(a.allocation["tf"], lm.model.space_, a.center, k, opts.seed + 1)
        P2, _ = predict(lm.model, X2)
        F2 = FM.full_model_units(lm, X2, os.path.join(out, "allocation_units"), **labels)
        a.allocation["check"] = FM.compare_full(P2, F2, tf.specs)


def record(study: ToleranceStudy, opts: ToleranceOptions) -> ToleranceStudy:
    """The report of ``study`` into ``opts.out`` and its MLflow run (``log_to_mlflow``)."""
    from pipelines.reports import tolerance as tolerance_report
    if opts.out:
        study.paths = tolerance_report.write(study.analysis, opts.out)
        if opts.tracking:
            study.run_id = log_to_mlflow(study.analysis, study.paths, opts.tracking_uri)
    return study


def log_to_mlflow(a, paths: dict, tracking_uri: str | None = None) -> str:
    """One MLflow run of its own (stage ``tolerance``): the file, design and settings as
    parameters, per CTQ the share, its interval, Cpk (and the full model's share and KS
    distance), the report as artifacts. Returns the run id.

    Parameters
    ----------
    a : analysis.Analysis
    paths : dict
        The report's files (``pipelines.reports.tolerance.write``).
    tracking_uri : str, optional

    Returns
    -------
    str
    """
    import mlflow

    from pipelines.tracking import store as tracking
    tracker = tracking.setup(tracking_uri)
    name = f"tolerance {os.path.basename(a.tf.path)}"
    with tracker.run(name, "tolerance") as run:
        mlflow.log_params({"tolerance_file": os.path.abspath(a.tf.path), "model": a.model_label,
                           "n_units": len(a.X), "seed": a.seed,
                           **{f"design.{k}": v for k, v in a.center.items()},
                           **{f"tolerance.{t.field}": t.describe(a.center[t.field])
                              for t in a.tf.tolerances}})
        ms = {}
        for _, r in a.summary.iterrows():
            c = r["ctq"]
            ms[f"{c}.mean"], ms[f"{c}.sd"] = r["mean"], r["sd"]
            if r["spec"]:
                ms.update({f"{c}.share_outside": r["share"], f"{c}.share_lo": r["share_lo"],
                           f"{c}.share_hi": r["share_hi"]})
                if r["cpk"] is not None:
                    ms[f"{c}.cpk"] = r["cpk"]
        for c, r in (a.verify or {}).get("ctqs", {}).items():
            ms[f"full.{c}.ks"] = r["ks"]
            if "full_share" in r:
                ms[f"full.{c}.share_outside"] = r["full_share"]
        mlflow.log_metrics({k: float(v) for k, v in ms.items() if v is not None
                            and np.isfinite(v)})
        for k in ("html", "md", "json"):
            mlflow.log_artifact(str(paths[k]), "tolerance")
        for f in paths["plots"]:
            mlflow.log_artifact(str(f), "tolerance/plots")
        return run.info.run_id
