"""The scipy/HiGHS reference against the paper's reported numbers and basic LP facts."""

import numpy as np
import pytest
from helpers import TABLE_I_25

import gecko_jax as gj


def test_fig8_plateau_matches_paper():
    # Paper, Fig. 8: "a plateau of solutions with a stability of ~0.51 N", reached at
    # (front 0, rear 90) and (front 90, rear 0). Ours: 0.5112 N at both ends.
    rb = gj.stickybot()
    for front, rear in [(0.0, 90.0), (90.0, 0.0)]:
        d = gj.lp_margin(rb, TABLE_I_25, 90.0, np.asarray(gj.stickybot_angles(front, rear)))
        assert round(float(d), 3) == 0.511


def test_fig9_inverted_optimum_matches_paper():
    # Paper, Fig. 9: optimum "d ~ 0.1 N" on the ceiling with the feet in opposition.
    # Ours: 0.0970 N at front 0, rear 180 (and along the band, e.g. front 172, rear 20).
    rb = gj.stickybot()
    d = gj.lp_margin(rb, TABLE_I_25, 180.0, np.asarray(gj.stickybot_angles(0.0, 180.0)))
    assert round(float(d), 3) == 0.097


def test_lp_solution_is_in_equilibrium_and_within_limits():
    rb = gj.stickybot()
    sol = gj.lp_solve(rb, TABLE_I_25, 60.0, np.array([-20.0, 20.0, 150.0, -150.0]))
    assert sol.status == 0
    theta = np.deg2rad(60.0)
    grav = 0.45 * 9.81 * np.array([0, -np.sin(theta), -np.cos(theta)])
    total = sol.forces_body.sum(0) + np.array([0, 0, sol.tail_force]) + grav
    np.testing.assert_allclose(total, 0, atol=1e-9)
    moments = np.cross(np.asarray(rb.foot_positions), sol.forces_body).sum(0)
    moments += np.cross(np.asarray(rb.tail_position), [0, 0, sol.tail_force])
    np.testing.assert_allclose(moments, 0, atol=1e-9)
    A, p = (np.asarray(x) for x in TABLE_I_25.rows())
    dist = (sol.forces_foot @ A.T - p) / np.linalg.norm(A, axis=1)
    assert dist.min() == pytest.approx(sol.margin, abs=1e-9)
    assert sol.tail_force >= sol.margin - 1e-9


def test_fore_aft_only_zeroes_lateral_forces():
    rb = gj.stickybot()
    sol = gj.lp_solve(rb, TABLE_I_25, 90.0, np.asarray(gj.stickybot_angles(0.0, 0.0)), lateral_internal=False)
    np.testing.assert_allclose(sol.forces_body[:, 0], 0, atol=1e-9)
    free = gj.lp_solve(rb, TABLE_I_25, 90.0, np.asarray(gj.stickybot_angles(0.0, 0.0)))
    assert sol.margin <= free.margin + 1e-9  # fewer internal forces, never a larger margin


def test_lp_margin_broadcasts():
    rb = gj.stickybot()
    ang = np.asarray(gj.stickybot_angles(np.array([0.0, 90.0]), 0.0))
    out = gj.lp_margin(rb, TABLE_I_25, np.array([[90.0], [180.0]]), ang)
    assert out.shape == (2, 2)
    assert out[0, 1] == pytest.approx(gj.lp_solve(rb, TABLE_I_25, 90.0, ang[1]).margin)
