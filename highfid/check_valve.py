"""Check valve from the charge node into a side of the loop (MODEL.md 2.5).

The poppet opens over a small pressure band above its cracking pressure instead of at a
step (MODEL.md 7: a step makes Newton stick); the flow through the opening follows the
smoothed orifice law. Flow only goes from the charge node into the side.
"""
from numba import njit

from ._jit import JIT

from .orifice import orifice_flow
from .smooth import closing_clamp01


@njit(**JIT)
def check_valve_flow(p_up, p_down, p_crack, band, area_max, cq, dp_t, w):
    """Flow [m^3/s] from ``p_up`` to ``p_down`` and (dQ/dp_up, dQ/dp_down).

    Shut below the cracking pressure; ``w`` blends the corners (fraction of ``band``).

    Parameters
    ----------
    p_up, p_down : float
        Upstream and downstream pressure [Pa].
    p_crack : float
        Cracking pressure difference [Pa].
    band : float
        Pressure rise [Pa] from cracking to full opening.
    area_max : float
        Full flow area [m^2].
    cq : float
        Flow coefficient Cd sqrt(2 / rho) [m^1.5 kg^-0.5] (``orifice.orifice_flow``).
    dp_t : float
        Laminar transition pressure [Pa].
    w : float
        Corner blend, a fraction of ``band``.

    Returns
    -------
    q : float
        Flow [m^3/s] from ``p_up`` to ``p_down``.
    dq_dp_up, dq_dp_down : float
        Its derivatives [m^3/(s Pa)].
    """
    dp = p_up - p_down
    s, ds = closing_clamp01((dp - p_crack) / band, w)
    a = area_max * s
    q, dq, k = orifice_flow(a, dp, cq, dp_t)
    dq_ddp = dq + k * area_max * ds / band
    return q, dq_ddp, -dq_ddp
