"""Smooth replacements for the kinks of valve and port geometry.

A ramp ``max(u, 0)`` and a clamp ``min(max(u, 0), 1)`` are replaced by C1 piecewise
quadratics of half-width ``w``: exact outside ``|u| > w``, with a continuous derivative
everywhere. Newton's method needs the finite, continuous Jacobian; the blend costs no
transcendental function, which matters in the integrator's inner loop.

Every function returns ``(value, d value / du)``.
"""
import math

from numba import njit

from ._jit import JIT


@njit(**JIT)
def ramp(u, w):
    """C1 ramp: 0 for u <= -w, u for u >= w, (u + w)^2 / (4 w) between.

    >>> ramp(2.0, 0.5)
    (2.0, 1.0)
    >>> ramp(0.0, 0.5)
    (0.125, 0.5)
    """
    if u <= -w:
        return 0.0, 0.0
    if u >= w:
        return u, 1.0
    s = u + w
    return s * s / (4.0 * w), s / (2.0 * w)


@njit(**JIT)
def clamp01(u, w):
    """C1 saturation of ``u`` to [0, 1] (ramp(u) - ramp(u - 1)); requires w < 0.5.

    >>> clamp01(0.5, 0.1)
    (0.5, 1.0)
    >>> clamp01(3.0, 0.1)
    (1.0, 0.0)
    """
    a, da = ramp(u, w)
    b, db = ramp(u - 1.0, w)
    return a - b, da - db


@njit(**JIT)
def smooth_abs(u, eps):
    """sqrt(u^2 + eps^2) - eps: zero at u = 0, |u| for |u| >> eps, smooth."""
    r = math.sqrt(u * u + eps * eps)
    return r - eps, u / r


@njit(**JIT)
def smooth_sign(u, eps):
    """u / sqrt(u^2 + eps^2), a sign function with a linear core of width eps."""
    r = math.sqrt(u * u + eps * eps)
    return u / r, eps * eps / (r * r * r)
