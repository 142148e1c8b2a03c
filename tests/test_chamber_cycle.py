"""One chamber through a revolution (``surrogate.chamber_cycle``): facts the reduced
ripple relies on."""
import math

import numpy as np

from highfid.params import Params
from highfid.smooth import SMOOTHING
from surrogate import ripple as R
from surrogate import rom as RM
from surrogate import rom_design as RD


def test_the_ripple_is_continuous_in_the_notch_length_across_a_node_of_the_angle_grid():
    """The full model's ripple is a smooth function of the notch length (2.6615, 2.6595,
    2.6581 % at 7.95, 8.00, 8.05 deg at the nominal design). At 8 deg the edge where the
    port lies wholly over the kidney falls on a node of the reduced model's 1-deg grid;
    the chamber must carry its pressure across that edge by the same law on both sides.
    Over 81 notch lengths from 7.9 to 8.1 deg no step between neighbours is more than
    twice the median step (a chamber snapped to the kidney's pressure there made one
    step 120 times the median)."""
    deg = np.linspace(7.9, 8.1, 81)
    designs = [Params.nominal().replace(notch_length=math.radians(d)).to_dict() for d in deg]
    p = {k: np.array([float(d[k]) for d in designs]) for k in designs[0]}
    P = RM.ripple_inputs(p, RD.derived_quantities(p))
    out = np.empty((len(P), 1))
    R.ripple_kernel(P, np.array([[1.0, 1.0, 1.0]]), R.N_STEPS, R.N_PHASE,
                    SMOOTHING.vacuum_floor_pa, RD.Z, out)
    step = np.abs(np.diff(out[:, 0]))
    assert step.max() < 2.0 * np.median(step)
