"""Laws that hold for all inputs (hypothesis): mirror symmetry and monotonicity in F_max."""

import numpy as np
from helpers import TABLE_I_25
from hypothesis import given, settings
from hypothesis import strategies as st

import gecko_jax as gj

angle = st.floats(-180.0, 180.0)
incline = st.floats(0.0, 180.0)


def _mirror(robot):
    fp = np.asarray(robot.foot_positions) * [-1.0, 1.0, 1.0]
    tp = None if robot.tail_position is None else np.asarray(robot.tail_position) * [-1.0, 1.0, 1.0]
    return gj.Robot(fp, robot.mass, tp)


@settings(max_examples=25, deadline=None)
@given(incline, st.lists(angle, min_size=4, max_size=4))
def test_mirror_symmetry(inc, angles):
    # Reflecting x -> -x maps foot angle phi to -phi (with L reversed; Eq. 1 is
    # even in F_L), so the margin is unchanged. Exact LP: to HiGHS tolerance.
    rb = gj.stickybot()
    a = np.asarray(angles)
    d = gj.lp_margin(rb, TABLE_I_25, inc, a)
    dm = gj.lp_margin(_mirror(rb), TABLE_I_25, inc, -a)
    assert abs(d - dm) <= 1e-7
    # Barrier: the same optimization problem up to a reordering, so to float64 round-off.
    b = float(gj.margin(rb, TABLE_I_25, inc, a))
    bm = float(gj.margin(_mirror(rb), TABLE_I_25, inc, -a))
    assert abs(b - bm) <= 1e-8


@settings(max_examples=25, deadline=None)
@given(incline, st.lists(angle, min_size=4, max_size=4), st.floats(0.5, 8.0), st.floats(0.01, 3.0))
def test_margin_nondecreasing_in_fmax(inc, angles, f_max, extra):
    # A larger F_max only shifts the F_T <= F_max planes outwards: the LP's
    # feasible set grows, so d* cannot fall.
    rb = gj.stickybot()
    a = np.asarray(angles)
    lo = gj.lp_margin(rb, gj.DirectionalAdhesion(1.0, 25.0, f_max), inc, a)
    hi = gj.lp_margin(rb, gj.DirectionalAdhesion(1.0, 25.0, f_max + extra), inc, a)
    assert hi >= lo - 1e-9
    # The barrier margin is within m/t of d*, so the law holds up to its gap bound.
    blo = float(gj.margin(rb, gj.DirectionalAdhesion(1.0, 25.0, f_max), inc, a))
    bhi = float(gj.margin(rb, gj.DirectionalAdhesion(1.0, 25.0, f_max + extra), inc, a))
    assert bhi >= blo - 17 / 2e4
