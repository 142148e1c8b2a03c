"""Latin-hypercube design spaces, high-fidelity labelling on Dask and a crash-safe store."""
