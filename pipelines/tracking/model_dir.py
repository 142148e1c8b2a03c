"""The files ``hst train`` writes into a model directory beside the models themselves:
``split.json`` (the data set and its held-out designs), ``tracking.json`` (each model's
MLflow run) and ``models.json`` (the manifest that makes the directory whole: written
last, checked by every reader). A training writes into a staging sibling that replaces
the directory when it is done (``staging``). Shared by the commands and ``stages``
(which import this, not each other)."""
from __future__ import annotations

import json
import os
from pathlib import Path

SPLIT_FILE = "split.json"
TRACKING_FILE = "tracking.json"


def read_split(models_dir) -> dict:
    """``MODELDIR/split.json``: the data set, the split settings and the held-out ids that
    ``hst train`` wrote (``pipelines.jobs.training.write_split``). ValueError when the
    directory has none or it is not a split file."""
    path = os.path.join(models_dir, SPLIT_FILE)
    if not os.path.isfile(path):
        raise ValueError(f"{models_dir!r} has no {SPLIT_FILE}: run `hst train --out "
                         f"{models_dir}` first")
    try:
        with open(path) as fh:
            doc = json.load(fh)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a split file of `hst train` ({type(exc).__name__}); "
                         "train the directory again") from None
    if not isinstance(doc, dict) or "test_ids" not in doc or "dataset" not in doc:
        raise ValueError(f"{path}: not a split file of `hst train` (no test_ids / dataset)")
    return doc


def read_tracking_file(models_dir) -> dict:
    """Model name -> its run (``run_id``, ``model_uri``, ``tracking_uri``); {} if none."""
    p = Path(models_dir) / TRACKING_FILE
    return json.loads(p.read_text()) if p.is_file() else {}


def write_tracking_file(models_dir, doc: dict) -> None:
    Path(models_dir, TRACKING_FILE).write_text(json.dumps(doc, indent=1))


# --- whole or not at all ---------------------------------------------------------------------
MANIFEST_FILE = "models.json"
"""Written last into a model directory: the training it holds (its data set and that
data set's fingerprint), every part with the SHA-256 of its ``model.json`` and of the
split. A directory without it is incomplete; parts that disagree with it are mixed."""
MANIFEST_FORMAT = 1
DISK_FULL = (28, 27, 122)
"""errno of a full device (ENOSPC), a file over ``ulimit -f`` (EFBIG) and a full quota."""


def _sha256(path: Path) -> str:
    import hashlib
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def lock_path(models_dir) -> Path:
    """The lock of a model directory, beside it (the directory itself is swapped)."""
    p = Path(models_dir).resolve()
    return p.parent / f".{p.name}.lock"


def write_manifest(directory, dataset_dir: str, dataset_digest: str, parts) -> dict:
    """The manifest of a finished training in ``directory`` (module docstring)."""
    import datetime
    import uuid
    d = Path(directory)
    doc = {"format": MANIFEST_FORMAT, "training": uuid.uuid4().hex,
           "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "dataset": str(dataset_dir), "dataset_digest": dataset_digest,
           "split_sha256": _sha256(d / SPLIT_FILE),
           "parts": {n: _sha256(d / n / "model.json") for n in parts}}
    tmp = d / (MANIFEST_FILE + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(d / MANIFEST_FILE)
    return doc


def check_complete(models_dir) -> dict:
    """The manifest of a whole model directory; ValueError with the reason for one that
    is not: no manifest (a training that did not finish, or one from before manifests), a
    manifest that is not of this format, a part or the split that another training wrote,
    a listed part that is gone."""
    d = Path(models_dir)
    p = d / MANIFEST_FILE
    if not p.is_file():
        raise ValueError(f"model directory {d} is incomplete: it has no {MANIFEST_FILE} (a "
                         "training into it did not finish, or it was written before model "
                         f"directories had one); train it again with `hst train --out {d}`")
    try:
        doc = json.loads(p.read_text())
        parts, split = dict(doc["parts"]), str(doc["split_sha256"])
        if doc.get("format") != MANIFEST_FORMAT:
            raise ValueError(f"format {doc.get('format')!r}")
    except (ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p} is not a model-directory manifest of format "
                         f"{MANIFEST_FORMAT} ({exc}); train the directory again") from None
    bad = []
    if not (d / SPLIT_FILE).is_file() or _sha256(d / SPLIT_FILE) != split:
        bad.append(SPLIT_FILE)
    for name, sha in parts.items():
        f = d / name / "model.json"
        if not f.is_file() or _sha256(f) != sha:
            bad.append(f"{name}/model.json")
    if bad:
        raise ValueError(f"model directory {d} mixes trainings: {', '.join(bad)} "
                         f"{'is' if len(bad) == 1 else 'are'} not the ones its {MANIFEST_FILE} "
                         "lists (written by another or an interrupted training); train it "
                         "again")
    return doc


def carry_over(final, tmp, split: dict, dataset_digest: str, skip) -> list[str]:
    """Copy into the staging directory ``tmp`` the models of the whole directory ``final``
    that a training of other models keeps: those trained on the same data set (its
    fingerprint) with the same held-out designs as ``split`` (``hst train --model gp``
    beside an earlier ``--model rom``). Models of another split or data set are not
    copied (they would mix trainings) and are named in the log. Returns the names kept."""
    import logging
    import shutil
    log = logging.getLogger("pipelines.tracking.model_dir")
    final = Path(final)
    if not (final / MANIFEST_FILE).is_file():
        return []
    try:
        doc = check_complete(final)
        old = json.loads((final / SPLIT_FILE).read_text())
    except ValueError:
        return []
    others = [n for n in doc["parts"] if n not in set(skip)]
    same = (doc.get("dataset_digest") == dataset_digest
            and all(old.get(k) == split.get(k) for k in
                    ("dataset", "test_ids", "calibration_ids", "boundary_ids")))
    if not same:
        if others:
            log.warning("train: %s in %s dropped: trained on another data set or split",
                        ", ".join(others), final)
        return []
    for n in others:
        shutil.copytree(final / n, Path(tmp) / n)
    runs = {n: r for n, r in read_tracking_file(final).items() if n in others}
    if runs:
        write_tracking_file(tmp, runs)
    return others


def carry_records(final, tmp, names) -> None:
    """Copy into the staging directory ``tmp`` the files ``names`` of the model directory
    ``final`` that record its life rather than one training (the growth record that each
    evaluated run appends, ``pipelines.reports.history.HISTORY_FILE``), so that the swap
    of a new training into place keeps them."""
    import shutil
    for name in names:
        src = Path(final) / name
        if src.is_file():
            shutil.copy2(src, Path(tmp) / name)


def part_of_models_dir(path) -> Path | None:
    """The model directory that holds model ``path`` (its parent with a split), or None."""
    p = Path(path).resolve()
    for d in (p, p.parent):
        if (d / SPLIT_FILE).is_file():
            return d
    return None


class staging:
    """``with staging(models_dir) as tmp:`` a training writes into ``tmp``, a sibling of
    the model directory; when the block ends without an error the two are swapped (the
    old directory renamed aside, ``tmp`` renamed into place, the old one removed), so a
    reader sees the old whole or the new whole; on an error ``tmp`` is removed and the
    old directory is untouched (a full disk included)."""

    def __init__(self, models_dir):
        self.final = Path(models_dir).resolve()
        self.tmp = self.final.parent / f".{self.final.name}.staging-{os.getpid()}"

    def __enter__(self) -> Path:
        import shutil

        from dataset.store import pid_alive
        self.final.parent.mkdir(parents=True, exist_ok=True)
        for left in self.final.parent.glob(f".{self.final.name}.*-*"):   # a killed run's
            pid = left.name.rsplit("-", 1)[-1]
            if left.is_dir() and pid.isdigit() and not pid_alive(int(pid)):
                shutil.rmtree(left, ignore_errors=True)
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        self.tmp.mkdir()
        return self.tmp

    def __exit__(self, kind, exc, tb) -> bool:
        import shutil
        if kind is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            if isinstance(exc, OSError) and exc.errno in DISK_FULL:
                before = ("the models there are as they were" if self.final.exists()
                          else "nothing was written")
                raise OSError(exc.errno, f"{exc.strerror}: the training into {self.final} "
                              f"could not be written ({before})") from None
            return False
        old = self.final.parent / f".{self.final.name}.old-{os.getpid()}"
        if self.final.exists():
            os.replace(self.final, old)
        os.replace(self.tmp, self.final)
        shutil.rmtree(old, ignore_errors=True)
        return False
