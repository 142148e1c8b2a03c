"""Valve plate: the flow area between a cylinder port and a kidney (paper eq 1-5).

Geometry (angles in rad, measured in the rotating group's frame, MODEL.md section 1):

* Kidney A is centred on theta = 0 (the arc cos(theta) > 0, paper eq 1), kidney B on
  theta = pi (cos(theta) < 0, eq 2); both are turned by the plate's indexing angle.
* The cylinder (barrel) port is an arc of width ``2c`` centred on the piston.
* Each kidney's full opening has half-span ``h``. Beyond each end a relief notch
  (silencing groove) of angular length ``phi_n`` gives an area that grows linearly to
  ``A_n`` as the cylinder port edge travels along it.
* Ideal timing (``lap = 0``): the cylinder port leaves one notch exactly at the dead
  centre where it reaches the next: h = pi/2 - c - phi_n - lap. A positive lap traps
  the chamber around each dead centre; a negative lap (underlap) connects both kidneys.

Area seen by a port centred at ``psi`` from the kidney centre:

    A = A_k * overlap(psi) + A_n * notch(psi)

where ``overlap`` is the exact overlap fraction of two arcs (sum of four ramps) and
``notch`` the fraction of each notch covered; both smoothed over ``w`` (see ``smooth``).
"""
import math

from numba import njit

from ._jit import JIT

from .smooth import clamp01, ramp

TWO_PI = 2.0 * math.pi


@njit(**JIT)
def wrap_pi(a):
    """Angle wrapped into [-pi, pi)."""
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)


@njit(**JIT)
def kidney_half_span(port_half_width, notch_length, lap):
    """Half-span h [rad] of a kidney's full opening (ideal timing at lap = 0)."""
    return 0.5 * math.pi - port_half_width - notch_length - lap


@njit(**JIT)
def kidney_area(psi, a_kidney, c, h, a_notch, phi_n, w):
    """Flow area [m^2] between the cylinder port at ``psi`` [rad] and one kidney.

    psi: port centre relative to the kidney centre, in [-pi, pi); a_kidney: full kidney
    area [m^2]; c: cylinder port half-width [rad]; h: kidney half-span [rad];
    a_notch: notch area at its root [m^2]; phi_n: notch length [rad]; w: edge
    smoothing [rad]. Returns (A, dA/dpsi).

    A port in the middle of the kidney sees the full area:

    >>> round(kidney_area(0.0, 119e-6, 0.26, 1.1, 3e-6, 0.14, 0.005)[0] * 1e6, 6)
    122.0
    """
    reach = h + phi_n + c + w
    if psi > reach or psi < -reach:
        return 0.0, 0.0
    inside = h - c - w
    if -inside < psi < inside:       # port wholly over the kidney, both notches behind it
        return a_kidney + a_notch, 0.0
    r1, d1 = ramp(psi + c + h, w)
    r2, d2 = ramp(psi - c + h, w)
    r3, d3 = ramp(psi + c - h, w)
    r4, d4 = ramp(psi - c - h, w)
    inv = 1.0 / (2.0 * c)
    ov = (r1 - r2 - r3 + r4) * inv
    dov = (d1 - d2 - d3 + d4) * inv
    wn = w / phi_n
    n1, e1 = clamp01((psi + c + h + phi_n) / phi_n, wn)
    n2, e2 = clamp01((h + phi_n + c - psi) / phi_n, wn)
    nt = n1 + n2 - 1.0
    dnt = (e1 - e2) / phi_n
    return a_kidney * ov + a_notch * nt, a_kidney * dov + a_notch * dnt
