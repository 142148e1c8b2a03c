"""The champion per CTQ: one model object that answers each CTQ with the model chosen
for it (issue 22: the best on the worse of its interior and boundary scores).

``PerCTQChampion(choice={ctq: model name})`` holds the fitted parts (``parts_``: name ->
``Surrogate``) and answers ``predict`` like any model: CTQ ``c`` comes from
``parts_[choice[c]]``, its std from the same part's calibrated interval. It is saved
as a directory like the hybrid: ``model.json`` plus one sub-directory per part used.
The choice and the scores it was made on are kept (``scores_``) and shown by the
report. Built by ``pipelines.jobs.training.compose_champion``.
"""
from __future__ import annotations

import os

import numpy as np

from .base import Surrogate
from .data import CTQS


class PerCTQChampion(Surrogate):
    """Each CTQ from the model named by ``choice[ctq]``.

    Parameters
    ----------
    choice : dict, optional
        ``{ctq: model name}`` for every CTQ of ``CTQS``.

    Attributes
    ----------
    parts_ : dict
        Model name -> fitted ``Surrogate``, the models ``choice`` names.
    scores_ : list
        The scores the choice was made on (rows of ``metrics.score_frame``).
    """

    name = "champion"
    supports_std = True
    skips_ctqs = True

    def __init__(self, choice: dict | None = None):
        self.choice = choice

    @classmethod
    def of(cls, choice: dict, parts: dict, scores: list | None = None) -> "PerCTQChampion":
        """A fitted champion from fitted ``parts`` (name -> model) that share one space.

        Parameters
        ----------
        choice : dict
            ``{ctq: model name}`` for every CTQ.
        parts : dict
            Model name -> fitted ``Surrogate`` (at least those ``choice`` names).
        scores : list, optional
            The scores the choice was made on, kept as ``scores_``.

        Returns
        -------
        PerCTQChampion
            Fitted: the space and version of the part of the first CTQ.

        Raises
        ------
        ValueError
            ``choice`` lacks a CTQ, or names a model not in ``parts``.
        """
        missing = [c for c in CTQS if c not in choice]
        if missing:
            raise ValueError(f"champion choice lacks the CTQs {missing}")
        used = {choice[c] for c in CTQS}
        unknown = sorted(used - set(parts))
        if unknown:
            raise ValueError(f"champion choice names models {unknown} that are not given")
        m = cls(choice={c: choice[c] for c in CTQS})
        m.parts_ = {n: parts[n] for n in sorted(used)}
        first = m.parts_[choice[CTQS[0]]]
        m.space_, m.version_ = first.space_, first.version_
        m.scores_ = list(scores or [])
        m.supports_std = all(p.supports_std for p in m.parts_.values())
        return m

    def _predict(self, X, return_std, wanted=None):
        mean = np.full((len(X), len(CTQS)), np.nan)
        std = np.full((len(X), len(CTQS)), np.nan) if return_std else None
        for name, part in self.parts_.items():
            cols = [k for k, c in enumerate(CTQS) if self.choice[c] == name
                    and (wanted is None or wanted[k])]
            if not cols:
                continue
            part_wanted = None if wanted is None else np.isin(np.arange(len(CTQS)), cols)
            m, s = part._predict_calibrated(X, return_std, part_wanted)
            mean[:, cols] = m[:, cols]
            if return_std and s is not None:    # a part without a std leaves NaN
                std[:, cols] = s[:, cols]
        return mean, std

    def _predict_calibrated(self, Xa, return_std, wanted=None):
        return self._predict(Xa, return_std, wanted)   # each part applies its own interval

    def _save_state(self, path):
        for name, part in self.parts_.items():
            part.save(os.path.join(path, name))
        return {"parts": sorted(self.parts_), "scores": self.scores_}

    def _load_state(self, state, path):
        from .registry import load_model
        self.parts_ = {n: load_model(os.path.join(path, n)) for n in state["parts"]}
        self.scores_ = list(state.get("scores") or [])
        self.supports_std = all(p.supports_std for p in self.parts_.values())
