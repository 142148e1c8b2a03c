"""The jobs' configuration, typed: the held-out split (``SplitConfig``), a training
(``TrainConfig``), a report (``ReportConfig``), and ``JobConfig``, what the whole job
does and where it writes (it gives the other three); the hyper-parameters of the main
job, the tables of a pipeline file that make one (``parse_stage_tables``), and the state
file of the last completed job. The command line builds these; no job reads arguments."""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from surrogate.registry import DEFAULT_MODELS, MODEL_NAMES

STATE_FILE = "state.json"
"""``ROOT/state.json`` (``MODELDIR/state.json`` for a pipeline file): what the last
completed job ran on; ``stages.run_job`` skips the work when nothing changed."""

FAST_HYPER: dict[str, dict] = {
    "rom": {},
    "mlp": {"n_members": 2, "max_epochs": 1500, "patience": 200},
    "gp": {"n_restarts": 2},
    "hybrid": {"gp_params": {"n_restarts": 2}},
    "mlp_physics": {"mlp_params": {"n_members": 2, "max_epochs": 1500, "patience": 200}},
}
"""Hyper-parameters of the main job (``hst run``): sized for a small data set on two cores."""


@dataclass(frozen=True)
class SplitConfig:
    """The shared held-out split (``surrogate.data.split_mask``) and which rows count."""

    test_fraction: float = 0.2
    split_seed: int = 0
    require_settled: bool = False

    @classmethod
    def from_split_file(cls, split: dict) -> "SplitConfig":
        """The settings a ``MODELDIR/split.json`` was written with."""
        return cls(split["test_fraction"], split["split_seed"],
                   split.get("require_settled", False))


@dataclass
class TrainConfig:
    """A training: which models, with which hyper-parameters, from which data set into
    which model directory (``pipelines.jobs.training.train``)."""

    dataset_dir: Path
    models_dir: Path
    models: tuple[str, ...] = DEFAULT_MODELS
    hyper: dict = field(default_factory=dict)
    """Per model over its defaults (``{}``: the model's own defaults)."""
    model_seed: int = 0
    """``random_state`` of every model that has one."""
    split: SplitConfig = SplitConfig()


@dataclass
class ReportConfig:
    """A report of a model directory's models (``pipelines.jobs.stages.report``)."""

    dataset_dir: Path
    models_dir: Path
    report_dir: Path
    spot_check: int = 4
    spot_seed: int | None = None
    workers: int | None = 2
    scheduler: str | None = None
    repeat: str | None = None
    """Pairs CSV of ``hst dataset repeat --out``: the R^2 ceilings of the label noise."""


@dataclass
class JobConfig:
    """What the stages do and where they write."""

    dataset_dir: Path
    models_dir: Path
    report_dir: Path
    n_designs: int = 48
    seed: int = 0
    batch_size: int | None = None
    workers: int | None = 2
    scheduler: str | None = None
    space: Path | None = None
    boundary_share: float | None = None
    """Share of each batch on the faces and corners (None: the project default for a new
    data set, ``dataset.generate.BOUNDARY_SHARE``; an existing one keeps its own)."""
    boundary_test: float | None = None
    """Boundary test set as a fraction of the designs (None: as ``boundary_share``)."""
    models: tuple[str, ...] = DEFAULT_MODELS
    hyper: dict = field(default_factory=lambda: json.loads(json.dumps(FAST_HYPER)))
    test_fraction: float = 0.2
    split_seed: int = 0
    model_seed: int = 0
    require_settled: bool = False
    learning_curve: tuple[float, ...] = (0.25, 0.5, 1.0)
    """Fractions of the training designs each model is refitted on for the learning
    curves (``pipelines.jobs.learning``): R^2 inside and on the boundary, and the CPU."""
    spot_check: int = 4
    spot_seed: int | None = None
    tracking_uri: str | None = None
    progress: bool | None = None

    def split_config(self) -> SplitConfig:
        return SplitConfig(self.test_fraction, self.split_seed, self.require_settled)

    def train_config(self) -> TrainConfig:
        return TrainConfig(self.dataset_dir, self.models_dir, tuple(self.models), self.hyper,
                           self.model_seed, self.split_config())

    def report_config(self) -> ReportConfig:
        return ReportConfig(self.dataset_dir, self.models_dir, self.report_dir,
                            self.spot_check, self.spot_seed, self.workers, self.scheduler)

    def key(self) -> str:
        """Hash of what decides the models and the report (not where they go)."""
        d = {k: v for k, v in asdict(self).items()
             if k not in ("dataset_dir", "models_dir", "report_dir", "workers", "scheduler",
                          "progress", "tracking_uri", "n_designs", "batch_size", "space")}
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def read_state(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}


# --- the stages of a pipeline file ----------------------------------------------------------------
_STAGE_KEYS = {
    "train": {"out", "models", "model", "test_fraction", "split_seed", "seed", "require_settled",
              "hyper", "tracking_uri"},
    "evaluate": {"learning_curve"},
    "report": {"dir", "spot_check", "spot_seed"},
}


def merged_hyper(extra, where: str, replace: bool = False) -> dict:
    """``FAST_HYPER`` with ``extra`` (model name -> table of hyper-parameters) on top:
    each model's table merged key by key, or ``replace``d whole (a pipeline file's
    ``[train.hyper]``); anything else is a ValueError naming ``where``."""
    if not isinstance(extra, dict):
        raise ValueError(f"{where} = {extra!r} must map model names ({', '.join(MODEL_NAMES)}) "
                         "to tables of hyper-parameters")
    hyper = json.loads(json.dumps(FAST_HYPER))
    for k, v in extra.items():
        if k not in MODEL_NAMES or not isinstance(v, dict):
            raise ValueError(f"{where} {k} = {v!r}: a table per model "
                             f"({', '.join(MODEL_NAMES)})")
        hyper[k] = dict(v) if replace else {**hyper.get(k, {}), **v}
    return hyper


def model_list(text: str) -> list[str]:
    """``all``, ``default`` or a comma-separated list of model names, checked
    (``OptionError`` naming the option ``models``)."""
    from pipelines.jobs.options import OptionError
    models = ({"all": list(MODEL_NAMES), "default": list(DEFAULT_MODELS)}.get(text)
              or text.split(","))
    bad = [m for m in models if m not in MODEL_NAMES]
    if bad:
        raise OptionError(f"{{models}}: {bad} are not models; choose from "
                          f"{', '.join(MODEL_NAMES)}", "models")
    return models


def main_job_config(root, n_designs: int = 60, seed: int = 0, workers: int = 2,
                    models: str = "default", hyper: str | None = None, spot_check: int = 4,
                    tracking_uri: str | None = None) -> JobConfig:
    """The main job's configuration (``hst run``, ``make run``) under the folder ``root``:
    its data set, models and report in ``root/dataset``, ``root/models``, ``root/report``.

    Parameters
    ----------
    root : path
    n_designs : int
        Designs of the data set in all (8 to 100000).
    seed, workers, spot_check : int
        Seed of a new data set, local Dask workers, new designs of the report's spot check.
    models : str
        ``default``, ``all`` or comma-separated model names (``model_list``).
    hyper : str or None
        JSON: hyper-parameters per model over the main job's (``merged_hyper``).
    tracking_uri : str or None

    Raises
    ------
    OptionError
        An option out of its range, unknown models or hyper-parameters that are not JSON.
    """
    from pipelines.jobs.options import OptionError
    if not 8 <= n_designs <= 100_000:
        raise OptionError(f"{{n_designs}} = {n_designs} is out of range: an integer in "
                          "[8, 100000]", "n_designs")
    try:
        extra = json.loads(hyper) if hyper else {}
    except json.JSONDecodeError as exc:
        raise OptionError(f"{{hyper}} {hyper!r} is not valid JSON ({exc})", "hyper") from None
    try:
        merged = merged_hyper(extra, "{hyper}")
    except ValueError as exc:
        raise OptionError(str(exc), "hyper") from None
    root = Path(root)
    return JobConfig(dataset_dir=root / "dataset", models_dir=root / "models",
                     report_dir=root / "report", n_designs=n_designs, seed=seed,
                     workers=workers, models=tuple(model_list(models)), hyper=merged,
                     spot_check=spot_check, tracking_uri=tracking_uri)


def parse_stage_tables(tables: dict, base: Path, where: str, dataset_dir: Path) -> JobConfig:
    """A ``JobConfig`` from a pipeline file's ``[train]``, ``[evaluate]`` and ``[report]``
    tables (relative paths against ``base``); errors name the file, key and value."""
    for sec, t in tables.items():
        if not isinstance(t, dict):
            raise ValueError(f"{where}: [{sec}] must be a table")
        unknown = set(t) - _STAGE_KEYS[sec]
        if unknown:
            raise ValueError(f"{where}: [{sec}] unknown key(s) {sorted(unknown)} "
                             f"(allowed: {', '.join(sorted(_STAGE_KEYS[sec]))})")
    tr, ev, rp = (tables.get(s, {}) for s in ("train", "evaluate", "report"))

    def path(t, key, default):
        v = t.get(key, default)
        if not isinstance(v, str) or not v.strip():
            raise ValueError(f"{where}: {key} = {v!r} must be a non-empty path")
        p = Path(os.path.expanduser(v))
        return Path(os.path.normpath(p if p.is_absolute() else base / p))

    if "model" in tr and "models" in tr:
        raise ValueError(f"{where}: [train] give models or model, not both")
    models = tr.get("models", tr.get("model", list(DEFAULT_MODELS)))
    if isinstance(models, str):
        models = {"all": list(MODEL_NAMES), "default": list(DEFAULT_MODELS)}.get(
            models, [models])
    bad = [m for m in models if m not in MODEL_NAMES]
    if bad or not models:
        raise ValueError(f"{where}: [train] models = {models!r}: choose from "
                         f"{', '.join(MODEL_NAMES)}")
    hyper = merged_hyper(tr.get("hyper") or {}, f"{where}: [train.hyper]", replace=True)

    def num(t, key, default, lo, hi, kind=float):
        v = t.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
            raise ValueError(f"{where}: {key} = {v!r} is out of range: a number in "
                             f"[{lo}, {hi}]")
        return kind(v)

    fractions = ev.get("learning_curve", list(JobConfig.learning_curve))
    if not isinstance(fractions, list) or not all(
            isinstance(f, (int, float)) and 0 < f <= 1 for f in fractions):
        raise ValueError(f"{where}: [evaluate] learning_curve = {fractions!r} must be a list "
                         "of training fractions in (0, 1]")
    rdir = path(rp, "dir", str(dataset_dir.parent / "report"))
    return JobConfig(
        dataset_dir=dataset_dir, models_dir=path(tr, "out", str(dataset_dir.parent / "models")),
        report_dir=rdir, models=tuple(models), hyper=hyper,
        test_fraction=num(tr, "test_fraction", 0.2, 0.01, 0.9),
        split_seed=num(tr, "split_seed", 0, 0, 2**31, int),
        model_seed=num(tr, "seed", 0, 0, 2**31, int),
        require_settled=bool(tr.get("require_settled", False)),
        learning_curve=tuple(float(f) for f in fractions),
        spot_check=num(rp, "spot_check", 4, 0, 1000, int) if "report" in tables else 0,
        spot_seed=rp.get("spot_seed"), tracking_uri=tr.get("tracking_uri"))
