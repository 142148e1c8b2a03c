"""Reduced (mean-value) models and learned surrogates of the HST CTQs."""
