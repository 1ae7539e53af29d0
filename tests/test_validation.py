"""Every bad input raises a ValueError naming the field and its accepted range, before any solve."""

import jax
import numpy as np
import pytest
from helpers import TABLE_I_25

import gecko_jax as gj

ANG = np.zeros(4)


@pytest.mark.parametrize("solve", [gj.margin, gj.lp_margin, gj.solve_margin])
@pytest.mark.parametrize(
    "robot, adhesion, incline, angles, match",
    [
        (gj.stickybot(mass=0.0), TABLE_I_25, 90.0, ANG, r"mass must be > 0 kg"),
        (gj.stickybot(mass=-1.0), TABLE_I_25, 90.0, ANG, r"mass must be > 0 kg"),
        (gj.stickybot(), gj.DirectionalAdhesion(0.0, 25.0, 3.0), 90.0, ANG, r"mu must be > 0"),
        (gj.stickybot(), gj.DirectionalAdhesion(-0.5, 25.0, 3.0), 90.0, ANG, r"mu must be > 0"),
        (gj.stickybot(), gj.DirectionalAdhesion(1.0, 95.0, 3.0), 90.0, ANG, r"alpha_deg .* \(0, 90\)"),
        (gj.stickybot(), gj.DirectionalAdhesion(1.0, 0.0, 3.0), 90.0, ANG, r"alpha_deg .* \(0, 90\)"),
        (gj.stickybot(), gj.DirectionalAdhesion(1.0, 25.0, 0.0), 90.0, ANG, r"f_max must be > 0 N"),
        (
            gj.stickybot(foot_positions=np.zeros((2, 3)) + [[0.1, 0, 0], [0, 0.1, 0]]),
            TABLE_I_25,
            90.0,
            np.zeros(2),
            r"at least 3 feet",
        ),
        (
            gj.stickybot(
                foot_positions=[[0.0, 0.1, -0.02], [0.0, 0.0, -0.02], [0.0, -0.1, -0.02], [0.0, -0.2, -0.02]],
                tail_position=None,
            ),
            TABLE_I_25,
            90.0,
            ANG,
            r"singular contact layout",
        ),
        (gj.stickybot(mass=float("nan")), TABLE_I_25, 90.0, ANG, r"mass must be finite"),
        (gj.stickybot(), gj.DirectionalAdhesion(1.0, 25.0, float("inf")), 90.0, ANG, r"f_max must be finite"),
        (gj.stickybot(), TABLE_I_25, float("nan"), ANG, r"incline_deg must be finite"),
        (gj.stickybot(), TABLE_I_25, 90.0, np.array([0.0, np.nan, 0, 0]), r"foot_angles_deg must be finite"),
        (gj.stickybot(), TABLE_I_25, 90.0, np.zeros(3), r"foot_angles_deg must have shape \(\.\.\., n_feet\)"),
        (gj.stickybot(foot_positions=np.zeros((4, 2))), TABLE_I_25, 90.0, ANG, r"foot_positions must have shape"),
        (gj.stickybot(tail_position=[0.0, -0.4]), TABLE_I_25, 90.0, ANG, r"tail_position must have shape \(3,\)"),
        (gj.stickybot(), TABLE_I_25, np.zeros(3), np.zeros((2, 4)), r"does not broadcast"),
        (gj.stickybot(), TABLE_I_25, 400.0, ANG, r"incline_deg must lie in \[-180, 180\] degrees.*got 400"),
        (
            gj.stickybot(),
            TABLE_I_25,
            np.array([0.0, -180.5]),
            np.zeros((2, 4)),
            r"incline_deg must lie in \[-180, 180\]",
        ),
        (
            gj.stickybot(),
            gj.PolyhedralLimit(np.zeros((0, 3)), np.zeros(0)),
            90.0,
            ANG,
            r"PolyhedralLimit.A must have at least one row",
        ),
    ],
)
def test_bad_input_raises_named_error(solve, robot, adhesion, incline, angles, match):
    with pytest.raises(ValueError, match=match):
        solve(robot, adhesion, incline, angles)


def test_polyhedral_limit_rows_are_checked():
    bad = gj.PolyhedralLimit(np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0, 0, 1.0]]), np.zeros(3))
    with pytest.raises(ValueError, match=r"PolyhedralLimit.A must have no zero row.*rows \[0\]"):
        gj.margin(gj.stickybot(), bad, 90.0, ANG)
    with pytest.raises(ValueError, match=r"shapes \(k, 3\) and \(k,\)"):
        gj.margin(gj.stickybot(), gj.PolyhedralLimit(np.eye(3), np.zeros(2)), 90.0, ANG)


def test_fore_aft_layout_singularity_is_mode_specific():
    # Feet on the body's centre line with an off-line tail: lateral foot forces
    # balance a yaw moment, but with f_x fixed to 0 the yaw moment sum x f_y is
    # identically zero, so fore-aft-only actuation is singular.
    rb = gj.Robot([[0.0, 0.14, -0.02], [0.0, 0.0, -0.02], [0.0, -0.14, -0.02]], 0.45, [0.05, -0.4, -0.02])
    assert np.isfinite(gj.lp_margin(rb, TABLE_I_25, 90.0, np.zeros(3)))
    with pytest.raises(ValueError, match=r"singular contact layout.*fore-aft-only"):
        gj.margin(rb, TABLE_I_25, 90.0, np.zeros(3), lateral_internal=False)


def test_settings_are_validated():
    with pytest.raises(ValueError, match=r"t_final must be > 0"):
        gj.BarrierSettings(t_final=-1.0)
    with pytest.raises(ValueError, match="max_iter must be an integer >= 1"):
        gj.BarrierSettings(max_iter=0)
    with pytest.raises(ValueError, match="bracket_tol must be > 0"):
        gj.BarrierSettings(bracket_tol=0.0)


def test_negative_inclines_are_valid_head_down():
    # Head-down on a wall (-90): gravity points towards the head (+Y).
    rb = gj.stickybot()
    d = float(gj.margin(rb, TABLE_I_25, -90.0, gj.stickybot_angles(180.0, 0.0)))
    assert d == pytest.approx(
        float(gj.lp_margin(rb, TABLE_I_25, -90.0, np.asarray(gj.stickybot_angles(180.0, 0.0)))), abs=2e-3
    )


def test_exact_mode_needs_float64():
    with pytest.raises(ValueError, match=r"exact LP mode.*needs dtype float64"):
        gj.margin(gj.stickybot(), TABLE_I_25, 90.0, ANG, settings=gj.BarrierSettings.exact(), dtype="float32")


def test_wrong_types_are_named():
    with pytest.raises(TypeError, match="gecko_jax.Robot"):
        gj.margin("robot", TABLE_I_25, 90.0, ANG)
    with pytest.raises(TypeError, match="rows\\(\\) method"):
        gj.margin(gj.stickybot(), (1.0, 25.0, 3.0), 90.0, ANG)


def test_host_checks_compute_what_the_solver_computes():
    """The checks run in numpy (no compilation): the equilibrium matrix and a scene's
    equilibrium from statics with xp=numpy, and the limit rows from one jitted call,
    against the jnp functions the solver traces. Tolerance: 1e-15 (the same
    operations; a dot may sum in another order)."""
    import jax.numpy as jnp

    from gecko_jax.model import contact, statics
    from gecko_jax.model.scene import from_robot

    rb = gj.stickybot()
    for lateral in (True, False):
        W_np = statics.equilibrium_matrix(rb.foot_positions, rb.tail_position, lateral, xp=np)
        W_j = statics.equilibrium_matrix(jnp.asarray(rb.foot_positions), jnp.asarray(rb.tail_position), lateral)
        assert isinstance(W_np, np.ndarray)
        np.testing.assert_allclose(W_np, np.asarray(W_j), rtol=0, atol=1e-15)
    scene = from_robot(rb, TABLE_I_25, 120.0, gj.stickybot_angles(20.0, 160.0))
    W_j, b_j = statics.scene_equilibrium(scene)
    host = jax.tree_util.tree_map(np.asarray, scene)
    W_np, b_np = statics.scene_equilibrium(host, xp=np)
    np.testing.assert_allclose(W_np, np.asarray(W_j), rtol=0, atol=1e-15)
    np.testing.assert_allclose(b_np, np.asarray(b_j), rtol=0, atol=1e-12)
    for limit in (TABLE_I_25, gj.DirectionalAdhesion(0.7, 30.0, 5.0, fn_max=9.0), gj.Coulomb(0.6), gj.Microspine()):
        for got, want in zip(contact.limit_rows(limit), limit.rows(), strict=True):
            np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-15, atol=0)
    # Inside an outer trace a concrete limit's rows stay concrete (the host checks read them).
    seen = []

    def traced(x):
        A, p = contact.limit_rows(TABLE_I_25)
        seen.append(np.asarray(A))  # raises on a tracer
        return x + p[-1]

    jax.jit(traced)(1.0)
    np.testing.assert_array_equal(seen[0], np.asarray(TABLE_I_25.rows()[0]))


def test_stickybot_angles_keeps_the_array_kind():
    import jax.numpy as jnp

    assert isinstance(gj.stickybot_angles(10.0, 170.0), np.ndarray)
    out = gj.stickybot_angles(jnp.asarray(10.0), 170.0)
    assert isinstance(out, jax.Array)
    np.testing.assert_array_equal(np.asarray(out), [-10.0, 10.0, 170.0, -170.0])
    assert jax.grad(lambda f: gj.stickybot_angles(f, 0.0)[1])(3.0) == 1.0
