"""The loop on the full model for the nearest robust design (``robust.search`` then
``robust_proof.prove``).

``robust_rounds``: search (the first round aims below the target by the half-width a
proof of K labels can promise, ``expected_half_width``: 13 % below at 500), prove with K
labels, and where the full model contradicts the surrogate, the labelled units nearest
the limit state join the model's data set as an infill batch (``infill_from_proof``), the
models are refitted (``infill.retrain``) and the search runs again, for at most R rounds.
An undecided proof whose surrogate agrees with the full model (the share is right, only its
interval too wide to decide) makes the next round aim lower: the aim times P over the
proof's upper end, and at least half the promised half-width lower. Every round is kept.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

from pipelines.design.robust import SearchResult, search
from pipelines.design.robust_share import CloudShares

ROUNDS = 3
VERIFY = 500
INFILL_UNITS = 24
"""Proof units nearest the limit state that an infill batch takes (beside every unit the
surrogate misclassified): a whole cloud of labels would pull a GP's length scales to it
(``docs/production.md``)."""


@dataclass
class Round:
    number: int
    target: float                      # the share the search aimed at
    search: SearchResult
    proof: object | None = None        # robust_proof.Proof
    infill_batch: int | None = None
    action: str = ""

    def to_dict(self) -> dict:
        return {"round": self.number, "target": self.target,
                "design": None if self.search.best is None else self.search.best.design,
                "moved": None if self.search.best is None else self.search.best.moved,
                "share": None if self.search.best is None else
                self.search.best.estimate.to_dict(),
                "full_model": None if self.proof is None else self.proof.to_dict(),
                "infill_batch": self.infill_batch, "action": self.action,
                "search_cpu_s": self.search.cpu_s,
                "search_candidates": self.search.candidates}


def robust_rounds(load, tf, start: dict, target: float, rounds: int = ROUNDS,
                  verify: int = VERIFY, out_dir: str = "robust", fixed=None, vary=(),
                  seed: int = 0, models_dir: str | None = None, workers=None,
                  scheduler=None, progress=None, on_round=None, labeller=None) -> list[Round]:
    """Search the nearest design, prove it with ``verify`` full-model labels, refit where
    the full model contradicts the surrogate, for at most ``rounds`` rounds (module
    docstring). ``load()`` gives the current model (a ``queries.Loaded``; called again
    after a refit); ``models_dir``: the models directory refits and infill go to (None:
    no refit, the loop stops at a contradiction)."""
    from pipelines.design import robust_proof
    out: list[Round] = []
    aim = float(target) / (1.0 + expected_half_width(verify)) if verify else float(target)
    for k in range(1, rounds + 1):
        lm = load()
        res = search(lm, tf, start, "nearest", aim, fixed=fixed, vary=vary, seed=seed,
                     progress=progress)
        rnd = Round(k, aim, res)
        out.append(rnd)
        if res.best is None:
            rnd.action = "no design reaches the target on the surrogate"
            _report(on_round, rnd)
            break
        if not verify:
            rnd.action = "not proven (no full-model labels asked)"
            _report(on_round, rnd)
            break
        rnd.proof = robust_proof.prove(
            CloudShares(lm.model, tf, seed=seed), lm, res.best.design, target, verify,
            os.path.join(out_dir, f"round{k}_proof_units"), seed=seed + 1000 + k,
            workers=workers, scheduler=scheduler, progress=progress, labeller=labeller)
        p = rnd.proof
        if p.status == "confirmed":
            rnd.action = "confirmed: done"
            _report(on_round, rnd)
            break
        if k == rounds:
            rnd.action = f"{p.status}: no rounds left"
            _report(on_round, rnd)
            break
        if not p.agrees:
            if models_dir is None:
                rnd.action = (f"{p.status}; the full model contradicts the surrogate, and a "
                              "registry model cannot be refitted here (a models directory can)")
                _report(on_round, rnd)
                break
            rnd.infill_batch = infill_from_proof(p, CloudShares(lm.model, tf), models_dir,
                                                 os.path.join(out_dir,
                                                              f"round{k}_proof_units"),
                                                 {"purpose": "robust", "round": k,
                                                  "target": target, "why": p.why})
            from pipelines.design.infill import retrain
            retrain(models_dir)
            rnd.action = (f"{p.status}; the full model contradicts the surrogate: infill "
                          f"batch {rnd.infill_batch}, models refitted")
        else:
            hw = expected_half_width(verify)
            aim = max(aim * min(target / max(p.hi, 1e-12), 1.0 / (1.0 + 0.5 * hw)), aim * 0.2)
            rnd.action = (f"{p.status}; the surrogate agrees with the full model: the next "
                          f"round aims at {100 * aim:.3g} %")
        _report(on_round, rnd)
    return out


def expected_half_width(k: int) -> float:
    """The relative half-width a proof of ``k`` labels can promise at a small share
    (``robust_share.REL_VAR``): 1.96 sqrt(3 / k), 0.15 at 500. The search's first round
    aims that much below the target, so that the proof of the design it finds can
    confirm it.

    >>> round(expected_half_width(500), 3)
    0.152
    """
    from pipelines.design.robust_share import REL_VAR
    from surrogate.metrics import Z95
    return Z95 * math.sqrt(REL_VAR / max(int(k), 1))


def _report(on_round, rnd) -> None:
    if on_round is not None:
        on_round(rnd)


def infill_from_proof(proof, cs, models_dir: str, units_dir: str, query: dict) -> int | None:
    """The proof units nearest the limit state (and every one the surrogate put on the
    wrong side) into the models directory's data set as one infill batch."""
    from dataset.space import sample_id
    from pipelines.design.infill import add_labelled
    from pipelines.design.robust_proof import near_limit_ids
    from pipelines.tracking.model_dir import read_split
    pick = near_limit_ids(proof, cs, INFILL_UNITS)
    names = cs.names
    ids = [sample_id(dict(zip(names, r)), names) for r in pick[names].to_numpy(float)]
    return add_labelled(read_split(models_dir)["dataset"], units_dir, query, ids=ids)
