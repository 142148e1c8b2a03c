"""The usable rows of a data set and the shared train/held-out split (the design space
they are read into is ``surrogate.space``).

This layer learns from frames, not directories: ``dataset_from_rows`` takes a data set's
rows and manifest as ``dataset.store`` reads them (``pipelines.jobs.evaluation.read_dataset``
joins the two). The manifest's ``"space"`` lists the sampled design
parameters (name, unit, nominal, lo, hi, scale 'linear'/'log'); an optional
``"derived"`` lists parameters set from a sampled one (``{"name", "source", "factor"}``,
optional ``"floor"``), e.g. the breakaway friction as a multiple of the Coulomb friction.
The parquet rows carry ``sample_id``, one column per design parameter, the four CTQs,
``status`` ('ok'/'failed'), ``error``, ``wall_s`` and ``batch``. Models train on the
rows with ``status == 'ok'``.

The split is a pure function of the sample ids: ids are ordered by a keyed hash
(``blake2b(seed:sample_id)``) and the first ``round(test_fraction * n)`` are held out,
so every model, every command and every re-run holds out the same designs.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import pandas as pd

from highfid.ctq import CTQ_NAMES

from .space import InputSpace, infer_derived

CTQS: tuple[str, ...] = tuple(CTQ_NAMES)
"""The four CTQ names every model predicts (``highfid.ctq.CTQ_NAMES``)."""

META_COLUMNS = ("sample_id", "status", "error", "wall_s", "batch")


@dataclass
class Dataset:
    """The usable rows of a data-set directory: designs ``X``, CTQs ``Y`` and ids.

    Built by ``dataset_from_rows``.

    Parameters
    ----------
    X : pandas.DataFrame
        Designs, one column per parameter of ``space``.
    Y : pandas.DataFrame
        Their CTQs (columns ``CTQS``: psi, N m, %).
    sample_id : pandas.Series of str
        The designs' ids.
    space : InputSpace
        The manifest's design space.
    path : str
        The data set's name in messages.
    n_rows : int
        Rows read, failed ones included.
    n_failed : int
        Rows dropped (failed, unsettled or non-finite).
    wall_s : pandas.Series, optional
        Simulation wall time per design [s].
    space_filling : pandas.Series of bool, optional
        True for the space-filling (LHS) designs; None: all space-filling (the
        field's note below).
    """

    X: pd.DataFrame
    Y: pd.DataFrame
    sample_id: pd.Series
    space: InputSpace
    path: str
    n_rows: int
    n_failed: int
    wall_s: pd.Series | None = None
    space_filling: pd.Series | None = None
    """True for the designs of space-filling (LHS) batches, False for those an adaptive
    rule chose (the manifest's per-batch ``sampling``) and for the boundary share of a
    batch (its faces-and-corners designs); None: all space-filling."""

    def subset(self, mask) -> "Dataset":
        """The designs selected by ``mask``, re-indexed from 0.

        Parameters
        ----------
        mask : array_like of bool, shape (n,)
            Which designs to keep.

        Returns
        -------
        Dataset
            The kept designs (``n_rows`` their number, ``n_failed`` 0).
        """
        mask = np.asarray(mask, bool)

        def part(s):
            return None if s is None else s[mask].reset_index(drop=True)
        return Dataset(self.X[mask].reset_index(drop=True), self.Y[mask].reset_index(drop=True),
                       self.sample_id[mask].reset_index(drop=True), self.space, self.path,
                       int(mask.sum()), 0, part(self.wall_s), part(self.space_filling))

    def heldout_mask(self, test_fraction: float = 0.2, seed: int = 0) -> np.ndarray:
        """The held-out designs (``split_mask``), drawn from the space-filling ones only:
        adaptive designs are never test designs, so accuracy figures stay comparable.

        Parameters
        ----------
        test_fraction : float, default 0.2
            Share of the space-filling designs held out, in (0, 1).
        seed : int, default 0
            Key of the hash order.

        Returns
        -------
        numpy.ndarray of bool, shape (n,)
            True for the held-out designs.

        Raises
        ------
        ValueError
            As ``split_mask``.
        """
        return split_mask(self.sample_id, test_fraction, seed, eligible=self.space_filling)


def test_batches(manifest: dict) -> set[int]:
    """The batches of a manifest that make its boundary test set (never trained on).

    Parameters
    ----------
    manifest : dict
        A data set's manifest (``"batches"``, each with ``"sampling"``).

    Returns
    -------
    set of int
        Numbers of the batches whose sampling role is 'test'.
    """
    return {int(b["batch"]) for b in manifest.get("batches", [])
            if (b.get("sampling") or {}).get("role") == "test"}


def boundary_ids(manifest: dict) -> set[str]:
    """Sample ids of the boundary share of the training batches: the last ``n_boundary``
    designs of each batch that has one (``dataset.sample.plan_batch``).

    Parameters
    ----------
    manifest : dict
        A data set's manifest.

    Returns
    -------
    set of str
        The boundary designs' sample ids.
    """
    out = set()
    for b in manifest.get("batches", []):
        k = int((b.get("sampling") or {}).get("n_boundary") or 0)
        if k and b.get("sample_ids"):
            out.update(b["sample_ids"][-k:])
    return out


def dataset_from_rows(rows: pd.DataFrame, manifest: dict, path: str = "",
                      require_settled: bool = False, part: str = "train") -> Dataset | None:
    """The usable rows of a data set's ``rows`` (every row of its batch files, as
    ``dataset.store.load_dataset(DIR, status=None)`` reads them) and its ``manifest``: the
    manifest's space and the rows with status 'ok'.

    ``require_settled`` also drops rows whose ``<ctq>_settled`` column (when present)
    is False. Rows with a non-finite CTQ or design value are dropped with the failed ones.
    ``part``: 'train' (the training and interior held-out designs) or 'test' (the
    boundary test set: None when there is none). The boundary test set never enters
    'train'. ``path`` names the data set in messages and in ``Dataset.path``.

    Parameters
    ----------
    rows : pandas.DataFrame
        Every row of the data set's batch files.
    manifest : dict
        Its manifest (``"space"``, optional ``"derived"``, ``"fixed"``, ``"batches"``).
    path : str, default ''
        The data set's name.
    require_settled : bool, default False
        Drop rows whose ``<ctq>_settled`` is False.
    part : {'train', 'test'}, default 'train'
        Which designs.

    Returns
    -------
    Dataset or None
        The usable rows; None for ``part='test'`` without a boundary test set.

    Raises
    ------
    ValueError
        The manifest has no space, a needed column is missing, no row is usable, or a
        sample id repeats.
    """
    if "space" not in manifest:
        raise ValueError(f"the manifest of {path} has no 'space'")
    space = InputSpace.from_dict(manifest)
    tests = test_batches(manifest)
    if "batch" in rows:
        in_test = rows["batch"].astype(int).isin(tests)
        if part == "test" and not in_test.any():
            return None
        rows = rows[in_test if part == "test" else ~in_test].reset_index(drop=True)
    elif part == "test":
        return None
    need = ["sample_id", "status", *space.names, *CTQS]
    missing = [c for c in need if c not in rows.columns]
    if missing:
        raise ValueError(f"data set {path!r} lacks the columns {missing}")
    if not space.derived:
        space = InputSpace(space.dims, infer_derived(rows, space), space.fixed)
    ok = rows["status"].astype(str) == "ok"
    if require_settled:
        for c in CTQS:
            if f"{c}_settled" in rows.columns:
                ok &= rows[f"{c}_settled"].astype(bool)
    vals = rows[[*space.names, *CTQS]].to_numpy(float)
    ok &= np.all(np.isfinite(vals), axis=1)
    good = rows[ok.to_numpy()].reset_index(drop=True)
    if len(good) == 0:
        raise ValueError(f"data set {path!r} has no usable rows (status 'ok', finite values) "
                         f"among {len(rows)}")
    if good["sample_id"].duplicated().any():
        dup = good["sample_id"][good["sample_id"].duplicated()].iloc[0]
        raise ValueError(f"data set {path!r}: sample_id {dup!r} appears more than once")
    return Dataset(X=good[space.names].astype(float), Y=good[list(CTQS)].astype(float),
                   sample_id=good["sample_id"].astype(str), space=space, path=path,
                   n_rows=len(rows), n_failed=int((~ok).sum()),
                   wall_s=good["wall_s"].astype(float) if "wall_s" in good else None,
                   space_filling=space_filling_rows(good, manifest))


def adaptive_batches(manifest: dict) -> set[int]:
    """The batches of a manifest whose designs an adaptive rule chose.

    Parameters
    ----------
    manifest : dict
        A data set's manifest.

    Returns
    -------
    set of int
        Batches whose sampling rule is not 'lhs' (the boundary test set excluded).
    """
    return {int(b["batch"]) for b in manifest.get("batches", [])
            if (b.get("sampling") or {}).get("rule", "lhs") != "lhs"
            and (b.get("sampling") or {}).get("role") != "test"}


def space_filling_rows(rows: pd.DataFrame, manifest: dict) -> pd.Series | None:
    """Per row: a Latin-hypercube design (None when the data set has no adaptive batch
    and no boundary share): the interior held-out designs are drawn from these.

    Parameters
    ----------
    rows : pandas.DataFrame
        Rows with ``batch`` and ``sample_id`` columns.
    manifest : dict
        The data set's manifest.

    Returns
    -------
    pandas.Series of bool or None
        True for rows of an LHS batch outside its boundary share; None when every row
        is space-filling (or the rows have no ``batch``).
    """
    chosen = adaptive_batches(manifest)
    edge = boundary_ids(manifest)
    if (not chosen and not edge) or "batch" not in rows:
        return None
    lhs = ~rows["batch"].astype(int).isin(chosen) & ~rows["sample_id"].astype(str).isin(edge)
    return lhs.reset_index(drop=True)


def hash_order(sample_ids, seed: int = 0) -> np.ndarray:
    """Positions of ``sample_ids`` sorted by the keyed hash blake2b(f"{seed}:{id}").

    Parameters
    ----------
    sample_ids : iterable of str
        The designs' ids.
    seed : int, default 0
        Key of the hash (``hashlib.blake2b``, 8-byte digest).

    Returns
    -------
    numpy.ndarray of int
        The positions in hash order (a stable sort of the hex digests).
    """
    keys = [hashlib.blake2b(f"{seed}:{s}".encode(), digest_size=8).hexdigest()
            for s in sample_ids]
    return np.argsort(np.array(keys), kind="stable")


def split_mask(sample_ids, test_fraction: float = 0.2, seed: int = 0,
               eligible=None) -> np.ndarray:
    """Boolean mask of the held-out designs: the first ``round(f n)`` in hash order of
    the ``eligible`` ones (default all; n counts the eligible designs).

    Parameters
    ----------
    sample_ids : iterable of str
        The designs' ids.
    test_fraction : float, default 0.2
        Share held out, in (0, 1).
    seed : int, default 0
        Key of the hash order (``hash_order``).
    eligible : array_like of bool, optional
        Designs that may be held out (default all).

    Returns
    -------
    numpy.ndarray of bool
        True for the held-out designs.

    Raises
    ------
    ValueError
        ``test_fraction`` outside (0, 1), or too few eligible designs for at least one
        held-out and one training design.

    Examples
    --------
    round(0.2 * 10) = 2 of 10 designs are held out, and the same two whatever the order
    the ids come in (the split is a function of the ids):

    >>> ids = np.array([f"d{i}" for i in range(10)])
    >>> m, r = split_mask(ids), split_mask(ids[::-1])
    >>> int(m.sum()), sorted(ids[m]) == sorted(ids[::-1][r])
    (2, True)
    """
    if not 0.0 < test_fraction < 1.0:
        raise ValueError(f"test_fraction must lie in (0, 1), got {test_fraction}")
    ids = list(sample_ids)
    ok = np.ones(len(ids), bool) if eligible is None else np.asarray(eligible, bool)
    n_test = int(round(test_fraction * int(ok.sum())))
    if n_test < 1 or n_test >= len(ids):
        raise ValueError(f"{int(ok.sum())} space-filling designs are too few for a held-out "
                         f"fraction of {test_fraction}")
    order = [i for i in hash_order(ids, seed) if ok[i]]
    mask = np.zeros(len(ids), bool)
    mask[order[:n_test]] = True
    return mask
