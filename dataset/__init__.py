"""Latin-hypercube design spaces, high-fidelity labelling on Dask and a crash-safe store.

``load_dataset(DIR, status='ok')`` and ``read_manifest(DIR)`` (from ``dataset.store``)
read a data set; ``generate(DIR, n)`` (``dataset.generate``) makes or extends one;
``DesignSpace`` (``dataset.space``) is the design space. Imported lazily, so that
``import dataset`` stays cheap.
"""
_EXPORTS = {"load_dataset": "store", "read_manifest": "store", "generate": "generate",
            "DesignSpace": "space"}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
