"""Smooth replacements for the kinks of valve and port geometry, and every smoothing
scale of the model in one place (``SmoothingScales``).

A ramp ``max(u, 0)`` and a clamp ``min(max(u, 0), 1)`` are replaced by C1 piecewise
polynomials of half-width ``w``: exact outside the blend, with a continuous derivative
everywhere. Newton's method needs the finite, continuous Jacobian; the blend costs no
transcendental function, which matters in the integrator's inner loop.

Two kinds of blend:

* ``ramp`` / ``clamp01``: centred on the kink (exact for ``|u| > w``). Used where the
  corner is a saturation (a valve fully open, a stop reached).
* ``closing_ramp`` / ``closing_clamp01``: the corners blended only *inside* the
  opening (exact zero for ``u <= 0``, and exact one for ``u >= 1``). Used for every flow area and every valve that
  must be shut when its geometry says so: a cylinder port that has left a kidney, a
  check valve below cracking, a spool edge that has covered its port. A centred blend
  leaves such an edge a quarter of its width open at the geometric closure: at ideal
  valve-plate timing a port at the dead centre then bridges both kidneys, and a motor
  stalled at that angle leaks the loop across, by an amount set by the blend width.

Every function returns ``(value, d value / du)``.
"""
import math
from dataclasses import dataclass, fields, replace

from numba import njit

from ._jit import JIT


@dataclass(frozen=True)
class SmoothingScales:
    """Every numerical smoothing scale of the model (none of them is physics).

    Each replaces a kink or a switch of the ideal law by a C1 blend over the stated
    width, so the Newton iteration sees a continuous Jacobian. Each is small next to the
    feature it smooths, and a CTQ must not depend on it (MODEL.md 6: halving or doubling
    any smoothing scale moves no CTQ by more than 0.5 %): ``scaled(f)`` multiplies all
    of them, and ``SolverSettings.smoothing`` passes such a factor to a run.

    Attributes
    ----------
    port_edge_rad : float
        Valve-plate port and notch edges [rad].
    motor_speed_rad_s : float
        |omega| and sign(omega) of the motor friction [rad/s].
    bristle_onset : float
        Onset of plastic sliding, a fraction of the bristle span [-].
    spool : float
        Solenoid current and spool edges, a fraction of full travel [-].
    check_band, shuttle_band : float
        Check-valve opening and shuttle shift, fractions of their bands [-].
    relief_pa : float
        Cracking corner of the relief valves [Pa].
    end_stop_m : float
        Contact of the servo end stops [m].
    vacuum_floor_pa : float
        Floor of the fluid law at zero absolute pressure [Pa].
    """

    port_edge_rad: float = 0.25 * math.pi / 180.0
    """Valve-plate port and notch edges, angle of rotation [rad] (``valve_plate``)."""
    motor_speed_rad_s: float = 1e-6
    """|omega| and sign(omega) of the motor friction [rad/s] (``friction``). Far below
    every sticking speed: the plastic term that caps a stuck bristle at breakaway is
    switched by them, so a body loaded slower than this scale would never break away."""
    bristle_onset: float = 0.05
    """Onset of plastic sliding in the bristle law, fraction of its span (``friction``)."""
    spool: float = 0.02
    """Solenoid current and spool metering edges, fraction of full travel
    (``swash_control``)."""
    check_band: float = 0.1
    """Check-valve opening, fraction of its opening band (``check_valve``)."""
    shuttle_band: float = 0.05
    """Shuttle spool shift, fraction of its band (``flushing``)."""
    relief_pa: float = 0.05e5
    """Cracking corner of the relief valves [Pa] (``relief``)."""
    end_stop_m: float = 2e-6
    """Contact of the servo end stops [m] (``swash_control``)."""
    vacuum_floor_pa: float = 10.0
    """Floor of the fluid law at zero absolute pressure [Pa] (``fluid``)."""

    def scaled(self, factor: float) -> "SmoothingScales":
        """Every scale multiplied by ``factor`` (> 0).

        Parameters
        ----------
        factor : float
            The multiplier, > 0.

        Returns
        -------
        SmoothingScales
            The scaled scales.

        Raises
        ------
        ValueError
            ``factor`` is not a finite number > 0.
        """
        if not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 0):
            raise ValueError(f"smoothing factor = {factor!r} is out of range: a number > 0")
        return replace(self, **{f.name: getattr(self, f.name) * factor for f in fields(self)})


SMOOTHING = SmoothingScales()
"""The scales every run uses (times ``SolverSettings.smoothing``)."""


@njit(**JIT)
def ramp(u, w):
    """C1 ramp: 0 for u <= -w, u for u >= w, (u + w)^2 / (4 w) between.

    Parameters
    ----------
    u : float
        The argument.
    w : float
        Half-width of the blend, > 0.

    Returns
    -------
    value, slope : float
        The ramp and its derivative.

    Examples
    --------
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
def closing_ramp(u, w):
    """C1 ramp that is exactly 0 for u <= 0 and exactly u for u >= 2 w.

    Between, u^2 / w - u^3 / (4 w^2): value and slope match at both ends, it rises
    monotonically and never exceeds u, so a closed opening is exactly closed.

    Parameters
    ----------
    u : float
        The argument.
    w : float
        Half of the blend's width (the blend spans [0, 2 w]), > 0.

    Returns
    -------
    value, slope : float
        The ramp and its derivative.

    Examples
    --------
    >>> closing_ramp(-1e-3, 0.5)
    (0.0, 0.0)
    >>> closing_ramp(1.0, 0.5)
    (1.0, 1.0)
    >>> closing_ramp(0.5, 0.5)
    (0.375, 1.25)
    """
    if u <= 0.0:
        return 0.0, 0.0
    w2 = 2.0 * w
    if u >= w2:
        return u, 1.0
    return u * u / w - u * u * u / (4.0 * w * w), 2.0 * u / w - 0.75 * u * u / (w * w)


@njit(**JIT)
def clamp01(u, w):
    """C1 saturation of ``u`` to [0, 1] (ramp(u) - ramp(u - 1)); requires w < 0.5.

    Parameters
    ----------
    u : float
        The argument.
    w : float
        Half-width of each corner's blend, < 0.5.

    Returns
    -------
    value, slope : float
        The saturation and its derivative.

    Examples
    --------
    >>> clamp01(0.5, 0.1)
    (0.5, 1.0)
    >>> clamp01(3.0, 0.1)
    (1.0, 0.0)
    """
    a, da = ramp(u, w)
    b, db = ramp(u - 1.0, w)
    return a - b, da - db


@njit(**JIT)
def closing_clamp01(u, w):
    """C1 saturation of ``u`` to [0, 1], exactly 0 for u <= 0 and exactly 1 for u >= 1:
    both corners are blended inside [0, 1] (``closing_ramp`` mirrored at the top), so an
    opening is shut when its geometry is and fully open when it is, and a switch reaches
    its full value where the ideal law does. Requires w <= 1/4.

    Parameters
    ----------
    u : float
        The argument.
    w : float
        Half-width of each corner's blend, <= 1/4.

    Returns
    -------
    value, slope : float
        The saturation and its derivative.

    Examples
    --------
    >>> closing_clamp01(0.0, 0.1)
    (0.0, 0.0)
    >>> closing_clamp01(0.5, 0.1)
    (0.5, 1.0)
    >>> closing_clamp01(1.0, 0.1)
    (1.0, 0.0)
    """
    if u < 0.5:
        return closing_ramp(u, w)
    r, dr = closing_ramp(1.0 - u, w)
    return 1.0 - r, dr


@njit(**JIT)
def smooth_abs(u, eps):
    """sqrt(u^2 + eps^2) - eps: zero at u = 0, |u| for |u| >> eps, smooth.

    Parameters
    ----------
    u : float
        The argument.
    eps : float
        Width of the smooth core, > 0.

    Returns
    -------
    value, slope : float
        sqrt(u^2 + eps^2) - eps and its derivative u / sqrt(u^2 + eps^2).
    """
    r = math.sqrt(u * u + eps * eps)
    return r - eps, u / r


@njit(**JIT)
def smooth_sign(u, eps):
    """u / sqrt(u^2 + eps^2), a sign function with a linear core of width eps.

    Parameters
    ----------
    u : float
        The argument.
    eps : float
        Width of the linear core, > 0.

    Returns
    -------
    value, slope : float
        u / sqrt(u^2 + eps^2) and its derivative eps^2 / (u^2 + eps^2)^(3/2).
    """
    r = math.sqrt(u * u + eps * eps)
    return u / r, eps * eps / (r * r * r)
