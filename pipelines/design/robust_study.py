"""A robust-design study end to end, as ``hst robust``, the explorer and a notebook run it:
the search on the surrogate (``robust``), the full-model proof (``robust_proof``), the
start design's share on the full model, the report, the design file and the MLflow run.

``robust_study(RobustOptions(...))`` is the whole study as the command runs it: it reads
the tolerance file, loads the model, finds the start design, checks the options and asks
the question. ``RobustStudy(lm, tf, start, ...)`` holds what every question shares;
``nearest``, ``minimize`` and ``pareto`` each return a ``RobustResult``
(``robust_result``): the found design, what moved, its share on the surrogate and on the
full model with their intervals, the rounds, and what it all cost.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pipelines.design import robust, robust_proof, robust_rounds
from pipelines.jobs.options import OptionError, count_in_range, share_option
from pipelines.design.robust_result import RobustResult, fm_text, pct
from pipelines.design.robust_share import CloudShares
from surrogate.share import Share

CLOUD_UNITS = 20_000
"""Plain surrogate units of each cloud the report draws."""
START_UNITS = 200
"""Plain full-model units of the start design's cloud (its share is large: a plain
sample's k of n says it well)."""
DEFAULT_OUT = os.path.join("data_store", "robust")
MAX_VERIFY = 100_000


class RobustStudy:
    """One start design, tolerance file and model (module docstring)."""

    def __init__(self, lm, tf, start: dict, fixed=None, vary=(), seed: int = 0,
                 models_dir: str | None = None, out_dir: str = "robust",
                 workers: int | None = None, scheduler: str | None = None,
                 progress=None, reload=None, labeller=None):
        self.lm, self.tf, self.start = lm, tf, dict(start)
        self.fixed, self.vary, self.seed = dict(fixed or {}), list(vary), seed
        self.models_dir, self.out_dir = models_dir, out_dir
        self.workers, self.scheduler, self.progress = workers, scheduler, progress
        self.reload = reload or (lambda: self.lm)
        self.labeller = labeller
        self.labels = 0
        self.proof_wall = 0.0

    # --- pieces -------------------------------------------------------------------------------
    def _label(self, X: pd.DataFrame, directory: str) -> pd.DataFrame:
        t0 = time.perf_counter()
        if self.labeller is not None:
            F = self.labeller(X)
        else:
            from pipelines.design.tolerance.full_model import full_model_units
            F = full_model_units(self.lm, X, directory, workers=self.workers,
                                 scheduler=self.scheduler, progress=self.progress)
        self.labels += len(X)
        self.proof_wall += time.perf_counter() - t0
        return F

    def _prove(self, lm, design: dict, target: float | None, n: int, name: str):
        t0, k0 = time.perf_counter(), self.labels
        p = robust_proof.prove(CloudShares(lm.model, self.tf, seed=self.seed), lm, design,
                               target if target is not None else 1.0, n,
                               os.path.join(self.out_dir, f"{name}_units"),
                               seed=self.seed + 1000 + len(name), workers=self.workers,
                               scheduler=self.scheduler, progress=self.progress,
                               labeller=self.labeller)
        if self.labeller is None or True:
            self.labels = k0 + n
            self.proof_wall += time.perf_counter() - t0
        return p

    def start_share(self, search_start, verify: int) -> dict:
        """The start design: its surrogate share and, with ``verify``, a plain full-model
        sample of its cloud (``START_UNITS``): k of n with the Clopper-Pearson interval."""
        from pipelines.design.tolerance.sampling import units
        from pipelines.design.tolerance.share import outside
        est = search_start.estimate
        out = {"design": dict(search_start.design), "share": est.to_dict()}
        if not verify:
            return out
        n = min(START_UNITS, verify)
        X = units(self.tf, self.lm.model.space_, search_start.design, n, self.seed + 17)
        F = self._label(X, os.path.join(self.out_dir, "start_units"))
        ok = (F.status == "ok").to_numpy()
        bad = np.zeros(int(ok.sum()), bool)
        for c, lim in self.tf.specs.items():
            bad |= outside(F[c].to_numpy(float)[ok], lim)
        sh = Share(int(bad.sum()), int(ok.sum()))
        out["full_model"] = {**sh.to_dict(), "text": sh.text, "plain": True,
                             "values": {c: F[c].to_numpy(float)[ok].tolist()
                                        for c in self.tf.specs}}
        return out

    def _result(self, mode, res, target=None) -> RobustResult:
        r = RobustResult(mode, target, {}, None, movable=res.movable, fixed=res.fixed)
        r.start_ctqs = dict(res.start.ctqs)
        if res.best is not None:
            r.design, r.moved = dict(res.best.design), dict(res.best.moved)
            r.share, r.ctqs = res.best.estimate.to_dict(), dict(res.best.ctqs)
        r.infeasible = mode == "nearest" and not res.feasible
        r.note = res.note
        r.cost = {"search_cpu_s": res.cpu_s, "search_wall_s": res.wall_s,
                  "candidates": res.candidates, "model_evaluations": res.model_evaluations}
        return r

    def _finish(self, r: RobustResult, search_start, verify: int) -> RobustResult:
        from pipelines.design.tolerance.sampling import units
        r.start = self.start_share(search_start, verify)
        space = self.lm.model.space_
        for key, design in (("start", search_start.design), ("found", r.design)):
            if design is None:
                continue
            X = units(self.tf, space, design, CLOUD_UNITS, self.seed + 3)
            P = self.lm.model.predict(X, extrapolate=True, ctqs=list(self.tf.specs))
            r.clouds[key] = {c: P[c].to_numpy(float) for c in self.tf.specs}
        r.cost.update(labels=self.labels, proof_wall_s=self.proof_wall)
        return r

    # --- the three questions ----------------------------------------------------------------
    def nearest(self, target: float, verify: int, rounds: int, say=print) -> RobustResult:
        """The nearest design whose share is at most ``target``, proven (``robust_rounds``)."""
        first = {}

        def on_round(rnd):
            first.setdefault("res", rnd.search)
            say(f"round {rnd.number}: " + ("no design" if rnd.search.best is None else
                ", ".join(f"{k} {v['from']:.4g} -> {v['to']:.4g}"
                          for k, v in rnd.search.best.moved.items()) or "the start")
                + (f"; full model {fm_text(rnd.proof.to_dict())}: {rnd.proof.status}"
                   if rnd.proof is not None else "") + f"; {rnd.action}")

        t0 = time.perf_counter()
        out = robust_rounds.robust_rounds(self.reload, self.tf, self.start, target, rounds, verify,
                                   self.out_dir, self.fixed, self.vary, self.seed,
                                   self.models_dir, self.workers, self.scheduler,
                                   self.progress, on_round, self.labeller)
        last = out[-1]
        r = self._result("nearest", last.search, target)
        r.rounds = [x.to_dict() for x in out]
        if last.proof is not None:
            r.full_model = last.proof.to_dict()
            r.proofs["after"] = last.proof
        r.cost["search_cpu_s"] = sum(x.search.cpu_s for x in out)
        r.cost["candidates"] = sum(x.search.candidates for x in out)
        r.cost["model_evaluations"] = sum(x.search.model_evaluations for x in out)
        self.labels = sum(x.proof.units + x.proof.failed for x in out if x.proof is not None)
        self.proof_wall = max(0.0, time.perf_counter() - t0
                              - sum(x.search.wall_s for x in out))
        return self._finish(r, out[0].search.start, verify)

    def minimize(self, verify: int, say=print) -> RobustResult:
        """The design of least share, with its full-model share."""
        res = robust.search(self.lm, self.tf, self.start, "minimize", fixed=self.fixed,
                            vary=self.vary, seed=self.seed)
        say(f"least share on the surrogate: {pct(res.best.estimate.to_dict())}")
        r = self._result("minimize", res)
        if verify:
            p = self._prove(self.lm, r.design, None, verify, "minimum")
            r.full_model, r.proofs["after"] = p.to_dict(), p
            r.full_model["status"] = "proven"
        return self._finish(r, res.start, verify)

    def pareto(self, ctq: str, verify: int, say=print) -> RobustResult:
        """The front of the share against ``ctq``; every design on it proven with at
        least 100 labels (``verify`` split over the front)."""
        res = robust.search(self.lm, self.tf, self.start, "pareto", ctq=ctq,
                            fixed=self.fixed, vary=self.vary, seed=self.seed)
        r = self._result("pareto", res)
        r.ctq = ctq
        each = max(100, verify // max(len(res.front), 1)) if verify else 0
        for i, c in enumerate(res.front):
            entry = {"design": c.design, "moved": c.moved, "share": c.estimate.to_dict(),
                     "ctq_value": c.ctqs[ctq], "ctqs": c.ctqs}
            if each:
                p = self._prove(self.lm, c.design, None, each, f"front{i}")
                entry["full_model"] = {**p.to_dict(), "status": "proven"}
                r.proofs[f"front{i}"] = p
            say(f"front design {i + 1} of {len(res.front)}: {ctq} {c.ctqs[ctq]:.4g}, share "
                f"{pct(entry['share'])}" + (f", full model {fm_text(entry['full_model'])}"
                                            if each else ""))
            r.front.append(entry)
        return self._finish(r, res.start, verify)

    # --- outputs --------------------------------------------------------------------------------
    def write_report(self, r: RobustResult) -> dict:
        from pipelines.reports import robust as report
        return report.write(r, self.out_dir, self.tf)

    def write_design(self, design: dict, path: str) -> str:
        """The found design as a design file: the model's base design with its design
        parameters (and their derived fields) at the found values."""
        import highfid
        from highfid import design_file

        from pipelines.design.queries import model_base
        prm = highfid.Params(model_base(self.lm)).replace(
            **self.lm.model.space_.changes_for(design))
        return design_file.write(prm, path, name="robust design (hst robust)")

    def log(self, r: RobustResult, paths: dict, tracking_uri: str | None = None):
        """An MLflow run of stage ``robust``: the question, the answer's shares, the cost
        and the report (None when the store cannot be reached)."""
        from pipelines.tracking import store as tracking
        try:
            import mlflow
            tracking.setup(tracking_uri)
            with mlflow.start_run(run_name=f"robust-{r.mode}"):
                mlflow.set_tags({"stage": "robust", "mode": r.mode, "status": r.status,
                                 "model": self.lm.label})
                mlflow.log_params({"target": r.target, "moved": ",".join(r.moved) or "-",
                                   "tolerance_file": self.tf.path, "ctq": r.ctq or "-"})
                ms = {"search_cpu_s": r.cost.get("search_cpu_s", 0.0),
                      "labels": r.cost.get("labels", 0)}
                if r.share:
                    ms.update(share=r.share["share"], share_hi=r.share["hi"])
                if r.full_model is not None:
                    ms.update(full_share=r.full_model["share"],
                              full_share_hi=r.full_model["hi"])
                mlflow.log_metrics({k: float(v) for k, v in ms.items()
                                    if v is not None and math.isfinite(float(v))})
                for p in paths.values():
                    if os.path.isfile(str(p)):
                        mlflow.log_artifact(str(p))
                return mlflow.active_run().info.run_id
        except Exception as exc:     # the work is done and written; the store is optional
            import sys
            print(f"hst: warning: the MLflow run was not logged ({type(exc).__name__}: "
                  f"{str(exc).splitlines()[0][:200]}); the report is in {self.out_dir}",
                  file=sys.stderr)
            return None


# --- the study as the command runs it -------------------------------------------------------
@dataclass
class RobustOptions:
    """What a robust-design study is asked (``hst robust``'s flags, in the library's words).

    Parameters
    ----------
    tolerances : str
        The tolerance file; it must have a ``[spec]``.
    model : str
        ``champion``, ``@ALIAS``, a registry version, ``models:/...`` or a models
        directory (needed for refits).
    tracking_uri : str, optional
        The MLflow store of the registry and of the study's run.
    design : highfid.Params, optional
        The start's whole design (a design file's); None: the model's nominal.
    values : dict
        Design-parameter values of the start on top of ``design``.
    nearest, minimize_share : bool
        The question: the nearest design whose share is at most ``target``, or the
        design of least share; ``pareto`` names a CTQ for the front of the share
        against it. Exactly one is asked.
    pareto : str, optional
    target : float, optional
        With ``nearest``: the largest share outside spec, in (0, 1).
    fixed : dict
        Design parameters held at a value (numbers or text).
    vary : list of str
        Operating conditions or oil properties moved too.
    verify : int
        Full-model labels of the proof (0 to ``MAX_VERIFY``; with ``pareto`` 0 or at
        least 100).
    rounds : int
        With ``nearest`` and a models directory: search, prove and refit rounds (1-10).
    seed : int
    design_out : str, optional
        A ``.toml`` design file the found design is written to.
    force : bool
        Overwrite ``design_out``.
    out : str, optional
        The report and proof units' directory; None: no report.
    workers, scheduler, progress
        The full model's labelling.
    tracking : bool
        Log the study as an MLflow run.
    """

    tolerances: str
    model: str = "champion"
    tracking_uri: str | None = None
    design: object | None = None
    values: dict = field(default_factory=dict)
    nearest: bool = False
    minimize_share: bool = False
    pareto: str | None = None
    target: float | None = None
    fixed: dict = field(default_factory=dict)
    vary: list = field(default_factory=list)
    verify: int = 500
    rounds: int = 3
    seed: int = 0
    design_out: str | None = None
    force: bool = False
    out: str | None = DEFAULT_OUT
    workers: int | None = None
    scheduler: str | None = None
    progress: bool | None = None
    tracking: bool = True

    def check(self) -> None:
        """The options' values and combinations.

        Raises
        ------
        OptionError
            Naming the option, its value and what is allowed.
        """
        if self.nearest and self.target is None:
            raise OptionError("{nearest} needs {target} P, the largest share outside spec "
                              "(e.g. 0.01)", "nearest", "target")
        if self.target is not None and not self.nearest:
            raise OptionError("{target} goes with {nearest}", "target", "nearest")
        if self.target is not None:
            share_option("target", self.target)
        count_in_range("verify", self.verify, 0, MAX_VERIFY, "")
        if self.pareto and 0 < self.verify < 100:
            raise OptionError(f"{{verify}} = {self.verify} is out of range with {{pareto}}: "
                              "0, or at least 100 (split over the front's designs)",
                              "verify", "pareto")
        count_in_range("rounds", self.rounds, 1, 10, "")
        if self.workers is not None:
            count_in_range("workers", self.workers, 1, 4096, "")
        if self.pareto:
            from surrogate.data import CTQS
            if self.pareto not in CTQS:
                raise OptionError(f"{{pareto}} = {self.pareto!r} is not a CTQ; choose from "
                                  f"{', '.join(CTQS)}", "pareto")
        if self.design_out:
            if not self.design_out.endswith(".toml"):
                raise OptionError(f"{{design_out}} = {self.design_out}: give a .toml file",
                                  "design_out")
            if os.path.exists(self.design_out) and not self.force:
                raise OptionError(f"{{design_out}} = {self.design_out} exists; give {{force}} "
                                  "to overwrite it", "design_out", "force")


def _quiet(line: str) -> None:
    """A ``say`` that says nothing."""


def robust_study(opts: RobustOptions, say=_quiet, refuse_infeasible: bool = True
                 ) -> RobustResult:
    """Run the robust-design study ``opts`` asks for: the search, the proof, the report,
    the design file and the MLflow run (module docstring).

    Parameters
    ----------
    opts : RobustOptions
    say : callable, optional
        Called with a line of each step (the search, each round).
    refuse_infeasible : bool
        A target no design meets raises ``OptionError`` before any report is written;
        False returns the result with ``infeasible`` and its ``note`` (the explorer
        shows it).

    Returns
    -------
    RobustResult
        With ``paths``, the report's files (empty without a report).

    Raises
    ------
    OptionError
        An option out of its range, at odds with the file or the model, or a target no
        design meets.
    """
    from pipelines.design import tolerance_file
    from pipelines.design.infill import models_dir_of
    from pipelines.design.queries import check_design_value, design_center, load
    from pipelines.design.tolerance.full_model import check_verifiable
    opts.check()
    tf = tolerance_file.read(opts.tolerances)
    if not tf.specs:
        raise OptionError(f"{{tolerances}} = {tf.path} has no [spec]: a share outside spec "
                          "needs spec limits, e.g. [spec] neutral_pressure_fn_psi = "
                          "{ max = 30.0 }", "tolerances")
    lm = load(opts.model, opts.tracking_uri)
    space = lm.model.space_
    start = design_center(lm, opts.design, opts.values)
    fixed = {k: check_design_value(space, k, v) for k, v in opts.fixed.items()}
    try:
        names = robust.movable(lm, fixed, opts.vary)
    except ValueError as exc:
        raise OptionError(f"{{fixed}}/{{vary}}: {exc}", "fixed", "vary") from None
    tolerance_file.check_against_space(tf, space, {**start, **fixed})
    if opts.verify:
        check_verifiable(lm)
    if opts.out:
        os.makedirs(opts.out, exist_ok=True)
    study = RobustStudy(lm, tf, start, fixed=fixed, vary=opts.vary, seed=opts.seed,
                        models_dir=models_dir_of(opts.model), out_dir=opts.out or ".",
                        workers=opts.workers, scheduler=opts.scheduler,
                        progress=opts.progress,
                        reload=(lambda: load(opts.model, opts.tracking_uri)))
    say(f"searching on {lm.label}: moves {', '.join(names)}"
        + (f"; fixed {', '.join(fixed)}" if fixed else ""))
    result = ask(study, opts, say)
    if result.infeasible and refuse_infeasible:
        raise OptionError(f"{{target}} = {opts.target:g}: {result.note}", "target")
    if opts.out:
        result.paths = study.write_report(result)
    if opts.design_out and result.design is not None:
        study.write_design(result.design, opts.design_out)
    if opts.tracking and opts.out:
        result.run_id = study.log(result, result.paths, opts.tracking_uri)
    return result


def ask(study: RobustStudy, opts: RobustOptions, say=_quiet) -> RobustResult:
    """The question of ``opts`` put to ``study``."""
    if opts.nearest:
        return study.nearest(opts.target, opts.verify, opts.rounds, say)
    if opts.minimize_share:
        return study.minimize(opts.verify, say)
    return study.pareto(opts.pareto, opts.verify, say)
