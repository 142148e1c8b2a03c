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

Area seen by a port centred at ``psi`` from the kidney centre (the overlap of two arcs
is a trapezoid in ``psi``; the notch fraction grows linearly along the notch):

    A = A_k * clamp((h + c - |psi|) / (2 c)) + A_n * clamp((h + phi_n + c - |psi|) / phi_n)

Both corners at zero are blended inside the opening only (``smooth.closing_clamp01``,
over the edge scale ``w``): a port that has geometrically left a kidney sees no area,
so at ideal timing a port at the dead centre is shut from both kidneys, whatever ``w``.
"""
import math

from numba import njit

from ._jit import JIT

from .smooth import closing_clamp01

TWO_PI = 2.0 * math.pi

MAX_BLEND_FRACTION = 0.2
"""Largest blend width of an edge as a fraction of the span it blends over (the clamp
needs <= 1/4): keeps a short notch well defined under a coarse edge scale."""


@njit(**JIT)
def wrap_pi(a):
    """Angle wrapped into [-pi, pi).

    Parameters
    ----------
    a : float
        An angle [rad].

    Returns
    -------
    float
        The same angle in [-pi, pi) [rad].
    """
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)


@njit(**JIT)
def kidney_half_span(port_half_width, notch_length, lap):
    """Half-span h [rad] of a kidney's full opening (ideal timing at lap = 0).

    Parameters
    ----------
    port_half_width : float
        Cylinder port half-width [rad].
    notch_length : float
        Notch length [rad].
    lap : float
        Overlap of port and kidney land [rad] (0: ideal timing).

    Returns
    -------
    float
        The half-span h [rad].
    """
    return 0.5 * math.pi - port_half_width - notch_length - lap


@njit(**JIT)
def kidney_area(psi, a_kidney, c, h, a_notch, phi_n, w):
    """Flow area [m^2] between the cylinder port at ``psi`` [rad] and one kidney.

    Parameters
    ----------
    psi : float
        Port centre relative to the kidney centre [rad], in [-pi, pi).
    a_kidney : float
        Full kidney area [m^2].
    c : float
        Cylinder port half-width [rad].
    h : float
        Kidney half-span [rad].
    a_notch : float
        Notch area at its root [m^2].
    phi_n : float
        Notch length [rad].
    w : float
        Edge smoothing [rad].

    Returns
    -------
    area : float
        The flow area [m^2].
    da_dpsi : float
        Its derivative [m^2/rad].

    Examples
    --------
    A port in the middle of the kidney sees the full area, one past the notch tip none:

    >>> round(kidney_area(0.0, 119e-6, 0.26, 1.1, 3e-6, 0.14, 0.005)[0] * 1e6, 6)
    122.0
    >>> kidney_area(1.1 + 0.14 + 0.26, 119e-6, 0.26, 1.1, 3e-6, 0.14, 0.005)
    (0.0, 0.0)
    """
    d = abs(psi)
    if d >= h + phi_n + c:
        return 0.0, 0.0
    if d <= h - c:                   # port wholly over the kidney, both notches behind it
        return a_kidney + a_notch, 0.0
    sgn = 1.0 if psi >= 0.0 else -1.0
    span = 2.0 * c
    ov, dov = closing_clamp01((h + c - d) / span, min(w / span, MAX_BLEND_FRACTION))
    nt, dnt = closing_clamp01((h + phi_n + c - d) / phi_n, min(w / phi_n, MAX_BLEND_FRACTION))
    area = a_kidney * ov + a_notch * nt
    return area, -sgn * (a_kidney * dov / span + a_notch * dnt / phi_n)
