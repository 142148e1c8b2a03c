"""A data set opened for generation: a new one's manifest (space, seed, base design,
solver settings and formulation, provenance, the boundary block), an existing one's
checks against the request (one data set never mixes spaces, seeds or formulations),
the boundary block and the designs it asks for, and the manifest reconciled with the
batch files (the files are the truth).
"""
from __future__ import annotations

import logging
from pathlib import Path

import highfid
from highfid import CTQ_NAMES, design_file
from highfid.formulation import REFERENCE
from highfid.specs import ParameterError

from . import store
from .provenance import provenance
from .sample import BOUNDARY_P, is_test_batch, n_boundary_of
from .space import DesignSpace

log = logging.getLogger("dataset.generate")

DEFAULT_BATCH_SIZE = 16
BOUNDARY_SHARE = 0.25
"""Default share of each space-filling batch that goes to the faces, edges and corners
(``sample.boundary_points``). Chosen by learning curves of interior and boundary error
(``benchmarks/boundary_share.py``; README, "Faces and corners")."""
BOUNDARY_TEST_SHARE = 0.2
"""Default share of a data set's designs (all of them, the optimiser's infill batches left
out) that form its boundary test set: designs on the faces and corners
(``sample.plan_boundary_test``), labelled like any batch and never trained on, where
optimisers end and the interior held-out designs do not look. ``--n 60`` labels 48
training and held-out designs and 12 boundary test designs (before this share, data sets
recorded a test set of 0.25 times their other designs, the same 1 in 5)."""


def boundary_record(share: float, test_share: float) -> dict:
    """The manifest's ``boundary`` block: the rule of the boundary designs, the share of
    each space-filling batch they take and the share of all designs that form the
    boundary test set."""
    n_boundary_of(16, share)                    # range check
    if not 0.0 <= test_share < 1.0:
        raise ParameterError("boundary_test", f"= {test_share!r} is out of range: the "
                             "share of the data set's designs in its boundary test set, 0 "
                             "(none) to below 1")
    return {"rule": f"each coordinate at one of its bounds with probability {BOUNDARY_P} "
                    "(either bound equally likely), the others uniform",
            "p_bound": BOUNDARY_P, "train_share": float(share),
            "test_share": float(test_share)}


def boundary_test_share(boundary: dict | None) -> float:
    """The share of all designs in the boundary test set, as a manifest's ``boundary``
    block records it. Data sets made before the share recorded ``test_fraction``, the
    test set's size over the other designs: f / (1 + f) of all, so they keep what they
    hold.

    >>> boundary_test_share({"test_share": 0.2}), boundary_test_share({"test_fraction": 0.25})
    (0.2, 0.2)
    """
    b = boundary or {}
    if "test_share" in b:
        return float(b["test_share"])
    f = float(b.get("test_fraction", 0.0))
    return f / (1.0 + f)


def design_targets(n: int, m: dict, infill: bool = False) -> tuple[int, int]:
    """(training and held-out designs, boundary test designs) that ``n`` designs in all
    hold in data set ``m``: the test set is its share of the designs other than the
    optimiser's infill batches (``infill``: the designs this call adds are infill too, so
    the test set stays as it is).

    >>> m = {"boundary": {"test_share": 0.2}, "batches": [], "n_designs": 0}
    >>> design_targets(60, m), design_targets(48, m), design_targets(7, m)
    ((48, 12), (38, 10), (6, 1))
    """
    s = boundary_test_share(m.get("boundary"))
    have_infill = sum(r["n"] for r in m.get("batches", [])
                      if (r.get("sampling") or {}).get("rule") == "infill")
    n_all_now = m.get("n_designs", 0) + m.get("n_boundary_test", 0)
    if infill:
        have_infill += max(0, n - n_all_now)
    n_test = int(round(s * max(0, n - have_infill)))
    return n - n_test, n_test


def project_boundary(directory, share: float | None, test: float | None) -> dict:
    """The boundary arguments of ``generate`` the commands pass: the project's defaults
    for a new data set, what the existing one keeps otherwise (unless given)."""
    new = not store.manifest_path(Path(directory)).exists()
    return {"boundary_share": share if share is not None or not new else BOUNDARY_SHARE,
            "boundary_test": test if test is not None or not new else BOUNDARY_TEST_SHARE}


def open_dataset(directory: Path, space: DesignSpace | None, seed: int | None,
                 batch_size: int | None, boundary: dict | None = None,
                 formulation: str | None = None) -> tuple[dict, DesignSpace]:
    """Create the manifest of a new data set, or check a request against an existing one.
    ``boundary`` (``boundary_record``) is kept by a new data set, and by an existing one
    that has none yet or is asked for other figures (they apply to its new batches).
    ``formulation`` (``highfid.formulation``, default the reference) is pinned in a new
    data set's solver settings; an existing one keeps its own, and asking for another is
    refused, so one data set never mixes two formulations."""
    settings = highfid.SolverSettings(
        **({} if formulation is None else {"formulation": formulation})).to_dict()
    if store.manifest_path(directory).exists():
        m = store.read_manifest(directory)
        have_f = m["solver_settings"].get("formulation", REFERENCE.name)
        if formulation is not None and formulation != have_f:
            raise ParameterError("formulation", f"= {formulation} differs from the "
                                 f"formulation {have_f} of data set {directory}; leave it "
                                 "out to extend the data set, or write to a new directory")
        have = DesignSpace.from_manifest(m, source=f"{directory}/{store.MANIFEST}")
        if space is not None and space.hash != m["space_hash"]:
            raise ValueError(f"design space {space.source} (hash {space.hash}) differs from "
                             f"the space of data set {directory} (hash {m['space_hash']}); "
                             "write it to a new directory")
        if seed is not None and seed != m["seed"]:
            raise ParameterError("seed", f"= {seed} differs from the seed {m['seed']} of data "
                                 f"set {directory}; leave it out to extend the data set, or "
                                 "write to a new directory")
        if space is not None and space.base is not None and \
                space.base.sha256 != design_file.digest(m["base_params"]):
            raise ValueError(f"base design {space.base.source} of space {space.source} "
                             f"differs from the base design data set {directory} was made "
                             "around; write it to a new directory")
        # today's values of the base: the pinned design file's, else the calibrated nominal
        _check_pinned(m, directory, settings, have.base_params().to_dict())
        if batch_size is not None:
            m["batch_size"] = batch_size
        if boundary is not None:
            m["boundary"] = boundary
        return m, have
    space = space or DesignSpace.default()
    base = space.base_params().to_dict()
    m = {"format": store.FORMAT, "format_version": store.FORMAT_VERSION,
         "space_name": space.name, "space_source": space.source,
         "space": space.parameters_list(), "derived": space.derived_list(),
         "space_hash": space.hash, "seed": 0 if seed is None else seed,
         "batch_size": batch_size or DEFAULT_BATCH_SIZE, "seeds": [], "batches": [],
         "ctq_names": list(CTQ_NAMES), "columns": store.columns(space.names),
         **provenance(), "solver_settings": settings, "base_params": base,
         "base_design": space.base.record() if space.base is not None else None,
         "boundary": boundary or boundary_record(0.0, 0.0), "created": store.now()}
    store.write_manifest(directory, m)
    return m, space


def _check_pinned(m: dict, directory: Path, settings: dict, base: dict) -> None:
    """A data set keeps the base design and solver settings it was created with, so all
    its batches are comparable. Check the model still accepts them; log differences
    from today's defaults."""
    try:
        highfid.Params(m["base_params"])
        highfid.SolverSettings.from_dict(m["solver_settings"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"data set {directory} was made with base parameters or solver "
                         f"settings this model no longer accepts ({exc}); write to a new "
                         "directory") from None
    for key, now_val in (("solver_settings", settings), ("base_params", base)):
        old = m[key]
        diff = sorted(k for k in set(old) | set(now_val) if old.get(k) != now_val.get(k))
        if diff:
            log.warning("%s of data set %s differ from the model's defaults in %s; the "
                        "data set keeps its own", key, directory, ", ".join(diff[:8]))


def reconcile(directory: Path, m: dict) -> dict:
    """Make the manifest agree with the batch files (the files are the truth) and drop
    the work of batches whose file was already written (a run killed after the rename)."""
    store.remove_temporaries(directory)
    files = store.batch_files(directory)
    for w in store.Work.pending(directory):
        if w.k in files:
            w.remove()
    known = {b["batch"]: b for b in m["batches"]}
    batches = []
    for k, path in files.items():
        rec = known.get(k)
        if rec is None:
            rec = dict(store.read_batch_record(path), sha256=store.file_sha256(path))
            log.warning("batch %05d: file present but missing from the manifest; restored "
                        "from the file's metadata", k)
        batches.append(rec)
    lost = sorted(set(known) - set(files))
    if lost:
        log.warning("batches %s are in the manifest but their files are gone; dropped", lost)
    m["batches"] = batches
    m["seeds"] = [b["seed"] for b in batches]
    train = [b for b in batches if not is_test_batch(b)]
    test = [b for b in batches if is_test_batch(b)]
    m["n_designs"] = sum(b["n"] for b in train)
    m["n_ok"] = sum(b["n_ok"] for b in train)
    m["n_failed"] = sum(b["n_failed"] for b in train)
    m["n_boundary_test"] = sum(b["n"] for b in test)
    m["n_boundary_test_failed"] = sum(b["n_failed"] for b in test)
    store.write_manifest(directory, m)
    return m
