"""Synthetic test fixtures for the surrogate tests: analytic functions on a design box.

Only for checking learning machinery and file formats; no CTQ value here comes from, or
stands in for, the simulator.
"""
import os

import numpy as np
import pandas as pd

from surrogate.data import CTQS
from surrogate.space import InputSpace, Dim

SPACE = InputSpace((Dim("pump_speed_rpm", 700.0, 1800.0, unit="rpm"),
                     Dim("load_pressure_psi", 600.0, 1500.0, unit="psi"),
                     Dim("viscosity", 0.018, 0.034, scale="log", unit="Pa s")))


def design(n, seed=0, space=SPACE):
    from scipy.stats import qmc
    u = qmc.LatinHypercube(d=len(space.dims), seed=seed).random(n)
    return pd.DataFrame(space.from_unit(u), columns=space.names)


def analytic(X):
    """Four smooth functions of the unit-cube coordinates (one spans two decades)."""
    u = SPACE.to_unit(X[SPACE.names].to_numpy())
    a, b, c = u[:, 0], u[:, 1], u[:, 2]
    return pd.DataFrame({
        CTQS[0]: 20.0 + 10.0 * np.sin(2.0 * a) + 5.0 * b * b,
        CTQS[1]: 25.0 + 8.0 * a * b - 4.0 * c,
        CTQS[2]: 150.0 + 60.0 * np.tanh(2.0 * (b - 0.5)) + 20.0 * a * c,
        CTQS[3]: np.exp(4.6 * a - 2.3 + 0.5 * c),
    })


def write_dataset(path, n=60, seed=0, failed=3):
    """A data-set directory in the store's format (``dataset.store``: ``_manifest.json``
    and one Parquet file per batch of 25 designs)."""
    from dataset import store
    os.makedirs(path, exist_ok=True)
    X = design(n, seed)
    Y = analytic(X)
    rows = pd.concat([X, Y], axis=1)
    rows.insert(0, "sample_id", [f"d{i:04d}" for i in range(n)])
    rows["status"] = "ok"
    rows["error"] = ""
    rows.loc[: failed - 1, "status"] = "failed"
    rows.loc[: failed - 1, list(CTQS)] = np.nan
    rows["wall_s"] = 2.0
    rows["batch"] = np.arange(n) // 25
    for b, part in rows.groupby("batch"):
        store.write_batch(path, int(b), part.to_dict("records"), SPACE.names, {})
    store.write_manifest(path, {"format": store.FORMAT, "format_version": store.FORMAT_VERSION,
                                **SPACE.to_dict()})
    return rows
