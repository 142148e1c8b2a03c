"""A robust-design study end to end, as ``hst robust``, the explorer and a notebook run it:
the search on the surrogate (``robust``), the full-model proof (``robust_proof``), the
start design's share on the full model, the report, the design file and the MLflow run.

``RobustStudy(lm, tf, start, ...)`` holds what every question shares; ``nearest``,
``minimize`` and ``pareto`` each return a ``RobustResult``: the found design, what moved,
its share on the surrogate and on the full model with their intervals, the rounds, and
what it all cost.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pipelines.design import robust, robust_proof, robust_rounds
from pipelines.design.robust_share import CloudShares
from surrogate.share import Share

CLOUD_UNITS = 20_000
"""Plain surrogate units of each cloud the report draws."""
START_UNITS = 200
"""Plain full-model units of the start design's cloud (its share is large: a plain
sample's k of n says it well)."""


@dataclass
class RobustResult:
    """The answer of one robust-design question."""

    mode: str
    target: float | None
    start: dict                       # design, surrogate share, full-model share
    design: dict | None               # the answer (None where no design meets the target)
    moved: dict = field(default_factory=dict)
    share: dict = field(default_factory=dict)        # surrogate: share, lo, hi, ...
    full_model: dict | None = None                   # robust_proof.Proof.to_dict()
    ctqs: dict = field(default_factory=dict)         # nominal CTQs of the answer
    start_ctqs: dict = field(default_factory=dict)
    rounds: list = field(default_factory=list)
    front: list = field(default_factory=list)        # pareto: one entry per design
    ctq: str | None = None
    infeasible: bool = False
    note: str = ""
    movable: list = field(default_factory=list)
    fixed: dict = field(default_factory=dict)
    cost: dict = field(default_factory=dict)         # cpu and labels
    run_id: str | None = None
    proofs: dict = field(default_factory=dict)       # name -> Proof (frames for plots)
    clouds: dict = field(default_factory=dict)       # start / found -> CTQ -> surrogate units

    @property
    def status(self) -> str:
        if self.mode == "pareto":
            return "front"
        if self.full_model is None:
            return "not proven"
        return self.full_model["status"]

    @property
    def confirmed(self) -> bool:
        return self.status == "confirmed"

    @property
    def answered(self) -> bool:
        """A design the full model confirmed (``nearest``; without a proof asked for, a
        design found), or an answer of the other two questions."""
        if self.mode == "nearest":
            return self.confirmed if self.full_model is not None else self.design is not None
        if self.mode == "pareto":
            return bool(self.front)
        return self.design is not None

    def to_dict(self) -> dict:
        fm = None
        if self.full_model is not None:
            f = self.full_model
            fm = {"units": f["units"], "outside": f["outside"], "share": f["share"],
                  "interval": [f["lo"], f["hi"]], "status": f["status"],
                  "agrees": f["agrees"], "why": f["why"]}
        return {"mode": self.mode, "target": self.target, "design": self.design,
                "moved": self.moved, "share": self.share, "full_model": fm,
                "confirmed": self.confirmed, "status": self.status, "rounds": self.rounds,
                "front": self.front, "ctq": self.ctq, "start": self.start,
                "ctqs": self.ctqs, "start_ctqs": self.start_ctqs, "note": self.note,
                "movable": self.movable, "fixed": self.fixed, "cost": self.cost,
                "mlflow_run_id": self.run_id}

    def lines(self) -> list[str]:
        """What the command prints: the answer first, as it is."""
        out = []
        st = self.start
        out.append(f"start: {pct(st['share'])} of units outside spec on the surrogate"
                   + (f"; full model {st['full_model']['text']}" if st.get("full_model")
                      else ""))
        if self.mode == "pareto":
            out.append(f"front of the share against {self.ctq} ({len(self.front)} designs):")
            for f in self.front:
                fm = f.get("full_model")
                out.append(f"  {self.ctq} {f['ctq_value']:.4g}: surrogate {pct(f['share'])}"
                           + (f", full model {fm_text(fm)} ({fm['units']} labels)"
                              if fm else ""))
            return out + [self.cost_line()]
        if self.design is None:
            return out + [f"no design found: {self.note}", self.cost_line()]
        out.append("moved: " + (", ".join(f"{k} {v['from']:.4g} -> {v['to']:.4g}"
                                          for k, v in self.moved.items()) or "nothing"))
        out.append(f"after: {pct(self.share)} of units outside spec on the surrogate")
        if self.full_model is not None:
            f = self.full_model
            verdict = {"confirmed": ": CONFIRMED", "refuted": ": REFUTED",
                       "undecided": ": UNDECIDED"}.get(f["status"], "")
            tgt = f" (target {100 * self.target:g} %)" if self.target else ""
            out.append(f"full model: {fm_text(f)} from {f['units']} labels "
                       f"({f['outside']} of them outside spec){verdict}{tgt}")
            for why in f["why"]:
                out.append(f"  the full model disagrees with the surrogate: {why}")
        for r in self.rounds:
            out.append(f"round {r['round']}: aimed at {100 * r['target']:.3g} %: "
                       f"{r['action']}")
        price = [f"{c} {self.start_ctqs[c]:.4g} -> {v:.4g}" for c, v in self.ctqs.items()
                 if c in self.start_ctqs]
        out.append("price in the nominal CTQs (surrogate): " + "; ".join(price))
        if self.mode == "nearest" and self.full_model is None:
            out.append("not proven on the full model (no labels asked for: --verify K)")
        elif self.mode == "nearest" and not self.confirmed:
            out.append(f"NOT an answer: the full model's proof is {self.status}")
        return out + [self.cost_line()]

    def cost_line(self) -> str:
        c = self.cost
        return (f"cost: search {c.get('search_cpu_s', 0):.0f} s CPU "
                f"({c.get('candidates', 0)} candidates, {c.get('model_evaluations', 0)} "
                f"surrogate evaluations); full model {c.get('labels', 0)} labels, "
                f"{c.get('proof_wall_s', 0):.0f} s")


def pct(share: dict) -> str:
    """A surrogate share with its interval."""
    return (f"{100 * share['share']:.3g} % ({100 * share['lo']:.3g}-"
            f"{100 * share['hi']:.3g} %)")


def fm_text(f: dict) -> str:
    """A full-model share with its interval."""
    return f"{100 * f['share']:.3g} % ({100 * f['lo']:.3g}-{100 * f['hi']:.3g} %)"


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
            from pipelines.design.tolerance import full_model_units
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
        from pipelines.design.tolerance import outside, units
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
        from pipelines.design.tolerance import units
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
