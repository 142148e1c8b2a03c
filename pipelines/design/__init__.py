"""Design-space answers on a surrogate: queries and optima (``queries``), the optimum
confirmed on the full model (``infill``), full-model sweeps, production variation."""
