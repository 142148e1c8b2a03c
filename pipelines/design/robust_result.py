"""The answer of one robust-design question (``robust_study``): the found design, what
moved, its share on the surrogate and on the full model with their intervals, the rounds,
what it all cost, and the lines ``hst robust`` prints of it.
"""
from __future__ import annotations

from dataclasses import dataclass, field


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
    paths: dict = field(default_factory=dict)        # the report's files (robust_study)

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
