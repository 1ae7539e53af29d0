"""Scenes (gecko_jax.model.scene): the robot path as one instance, non-coplanar contacts, contact models,
rotation invariance, gradients with respect to normals and gravity, and bad scenes.

References: HiGHS through ``gecko_jax.solve.reference`` (``lp_solve`` for robots, ``lp_scene`` built
from a scene's plain arrays, both apart from the solver's row builder) and central finite
differences. Tolerances: smoothed margins lie in ``[d* - gap_bound, d*]`` (the barrier's
duality-gap bound m/t), plus 1e-9 N for HiGHS' own tolerance.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import TABLE_I_25, random_case
from hypothesis import given, settings
from hypothesis import strategies as st

import gecko_jax as gj
from gecko_jax.model import contact as C
from gecko_jax.model import scene
from gecko_jax.model.validation import check_scene
from gecko_jax.solve import reference

HIGHS_TOL = 1e-9


def _in_gap(smoothed, exact, gap):
    assert np.all(smoothed <= exact + HIGHS_TOL), (smoothed, exact)
    assert np.all(smoothed >= exact - gap - HIGHS_TOL), (smoothed, exact, gap)


def corner_scene(angle_deg=90.0, limit=None, mass=0.45):
    """Four adhesive feet in a vertical inside corner: two on each wall, the walls meeting at ``angle_deg``."""
    # The normal cap keeps the squeeze between the walls bounded (see DirectionalAdhesion.fn_max).
    limit = TABLE_I_25.replace(fn_max=3.0) if limit is None else limit
    half = np.deg2rad(angle_deg) / 2.0
    contacts = []
    for k, side in enumerate((-1.0, 1.0)):
        # Wall k's outward normal (horizontal), and its in-wall horizontal direction away from the edge.
        n = np.array([side * np.cos(half), 0.0, np.sin(half)])
        along = np.array([side * np.sin(half), 0.0, -np.cos(half)])
        for j, y in enumerate((0.12, -0.12)):
            pos = 0.1 * along + np.array([0.0, y, 0.0]) - 0.04 * n
            R = scene.frame_from_normal(n, np.array([0.0, 1.0, 0.0]))
            contacts.append(scene.contact(limit, pos, np.asarray(R), name=f"w{k}f{j}"))
    # Gravity along -y (the corner's edge is vertical, the body head-up).
    return scene.Scene(tuple(contacts), np.array([0.0, -1.0, 0.0]), mass)


@pytest.mark.full
def test_robot_path_equals_hand_built_scene_and_lp_scene():
    # The robot API (solve_margin) against a scene built contact by contact with scene.contact
    # and foot_rotation, and lp_scene (scene arrays) against lp_solve (robot arrays).
    rng = np.random.default_rng(3)
    for _ in range(4):
        case = random_case(rng, lateral_internal=True)
        rb, adh = case.robot, case.adhesion
        R = np.asarray(scene.foot_rotation(np.deg2rad(case.angles_deg)))
        cs = [scene.contact(adh, rb.foot_positions[i], R[i]) for i in range(rb.n_feet)]
        if rb.tail_position is not None:
            cs.append(scene.contact(C.Unilateral(), rb.tail_position))
        g = np.asarray(scene.gravity_from_incline(np.deg2rad(case.incline_deg)))
        sc = scene.Scene(tuple(cs), g, rb.mass)
        a = gj.solve_margin(rb, adh, case.incline_deg, case.angles_deg)
        b = gj.solve_scene(sc)
        assert abs(float(a.margin) - float(b.margin)) <= 1e-9
        ref = reference.lp_scene(sc).margin
        assert abs(ref - reference.lp_solve(rb, adh, case.incline_deg, case.angles_deg).margin) <= 1e-8
        _in_gap(float(b.margin), ref, float(b.gap_bound))


@pytest.mark.full
def test_hexapod_fore_aft_scene_matches_lp():
    feet = np.array(
        [
            [0.08, 0.16, -0.02],
            [-0.08, 0.16, -0.02],
            [-0.1, 0.0, -0.02],
            [0.1, 0.0, -0.02],
            [-0.08, -0.16, -0.02],
            [0.08, -0.16, -0.02],
        ]
    )
    rb = gj.Robot(feet, 0.6, [0.0, -0.45, -0.02])
    inc = np.array([30.0, 90.0, 120.0])
    ang = np.array([[0, 0, 20, -20, 180, -180]] * 3, float)
    sc = scene.from_robot(rb, TABLE_I_25, inc, ang, lateral_internal=False)
    sol = gj.solve_scene(sc)
    ref = reference.lp_scene_margin(sc)
    np.testing.assert_allclose(ref, gj.lp_margin(rb, TABLE_I_25, inc, ang, lateral_internal=False), atol=1e-8)
    _in_gap(np.asarray(sol.margin), ref, np.asarray(sol.gap_bound))


def test_corner_scene_against_highs_and_exact_mode():
    for ang in (60.0, 90.0, 135.0, 180.0):
        sc = corner_scene(ang)
        check_scene(sc)
        ref = reference.lp_scene(sc).margin
        sm = gj.solve_scene(sc)
        ex = gj.solve_scene(sc, settings=gj.BarrierSettings.exact())
        assert bool(sm.converged) and bool(ex.converged)
        _in_gap(float(sm.margin), ref, float(sm.gap_bound))
        assert float(ex.lower) - 1e-7 <= ref <= float(ex.upper) + 1e-7


@pytest.mark.full
@settings(max_examples=12, deadline=None)
@given(st.floats(-np.pi, np.pi), st.floats(-1.5, 1.5), st.floats(-np.pi, np.pi), st.floats(60.0, 180.0))
def test_rotating_scene_and_gravity_together_leaves_margin(yaw, pitch, roll, corner):
    # Invariance: the body frame is a choice; rotating every position, frame and gravity by one R
    # is the same physical scene (the smoothed margin too: the barrier problem is the same up to rounding).
    sc = corner_scene(corner)
    cz, sz, cy, sy, cx, sx = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    R = (
        np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
        @ np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        @ np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    )
    a = float(gj.scene_margin(sc))
    b = float(gj.scene_margin(scene.rotate_scene(sc, R)))
    assert abs(a - b) <= 1e-8


@pytest.mark.full
def test_gravity_from_rpy_is_the_incline_for_roll():
    th = np.linspace(-np.pi, np.pi, 7)
    np.testing.assert_allclose(scene.gravity_from_rpy(th, 0.0 * th, 0.3), scene.gravity_from_incline(th), atol=1e-15)
    g = np.asarray(scene.gravity_from_rpy(0.4, -0.7, 1.1))
    assert abs(np.linalg.norm(g) - 1.0) < 1e-15


@pytest.mark.full
def test_gradients_wrt_normals_and_gravity_match_finite_differences():
    # d margin / d (wall tilt of one contact's frame) and d margin / d (gravity direction angle).
    base = corner_scene(100.0)

    def with_params(tilt, gang):
        cs = list(base.contacts)
        c0 = cs[0]
        cT, sT = jnp.cos(tilt), jnp.sin(tilt)
        Rt = jnp.array([[1.0, 0.0, 0.0], [0.0, cT, -sT], [0.0, sT, cT]])
        cs[0] = c0.replace(rotation=Rt @ jnp.asarray(c0.rotation))
        g = jnp.stack([jnp.sin(gang), -jnp.cos(gang), 0.0 * gang])
        return base.replace(contacts=tuple(cs), gravity=g)

    def f(tilt, gang):
        return gj.solve_scene(with_params(tilt, gang)).margin

    g_tilt, g_grav = jax.grad(f, argnums=(0, 1))(0.1, 0.2)
    h = 1e-5
    fd_tilt = (f(0.1 + h, 0.2) - f(0.1 - h, 0.2)) / (2 * h)
    fd_grav = (f(0.1, 0.2 + h) - f(0.1, 0.2 - h)) / (2 * h)
    # Central differences of a smooth function with float64 solves converged to a decrement of
    # 1e-5: their error is O(h^2) plus the solve's noise over h, about 1e-6 relative here.
    np.testing.assert_allclose(float(g_tilt), float(fd_tilt), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(float(g_grav), float(fd_grav), rtol=1e-5, atol=1e-7)
    assert abs(float(g_tilt)) > 1e-3 and abs(float(g_grav)) > 1e-3  # both actually move the margin


@pytest.mark.full
def test_batched_scenes_equal_one_by_one():
    scs = [corner_scene(a) for a in (70.0, 110.0, 150.0)]
    batch = scene.stack_scenes(scs)
    sol = gj.solve_scene(batch)
    for i, s in enumerate(scs):
        assert abs(float(sol.margin[i]) - float(gj.scene_margin(s))) <= 1e-10


# ----------------------------------------------------------------------------
# Contact models against their defining rows, with hand-made forces inside and outside.


def _admits(limit, f):
    A, p = (np.asarray(x) for x in limit.rows())
    return bool(np.all(A @ np.asarray(f, float) >= p - 1e-12))


def test_coulomb_pyramid():
    lim = C.Coulomb(0.5, facets=8, fn_max=10.0)
    A, _ = lim.rows()
    assert A.shape == (10, 3)
    assert _admits(lim, [0.0, 0.0, 1.0])
    r_in = 0.5 * np.cos(np.pi / 8) * 0.999  # inscribed radius of the 8-facet pyramid at F_N = 1
    for t in np.linspace(0, 2 * np.pi, 17):
        assert _admits(lim, [r_in * np.cos(t), r_in * np.sin(t), 1.0])
    assert not _admits(lim, [0.501, 0.0, 1.0])  # outside the true cone
    assert not _admits(lim, [0.0, 0.0, -0.1])  # pulling
    assert not _admits(lim, [0.0, 0.0, 10.5])  # over the cap
    with pytest.raises(ValueError, match="facets"):
        C.Coulomb(0.5, facets=3)
    with pytest.raises(ValueError, match="mu"):
        C.Coulomb(0.0)


def test_unilateral_and_microspine():
    u = C.Unilateral()
    assert _admits(u, [0, 0, 2.0]) and not _admits(u, [0, 0, -1e-3])
    assert np.asarray(u.force_basis()).shape == (3, 1)
    m = C.Microspine(beta_deg=15.0, gamma_deg=20.0, f_max=3.0)
    assert _admits(m, [0.0, 2.0, 0.0])  # pulled along T
    assert _admits(m, [0.0, 2.0, -2.0 * np.tan(np.deg2rad(15.0)) * 0.999])  # pull-off within beta
    assert not _admits(m, [0.0, 2.0, -2.0 * np.tan(np.deg2rad(15.0)) * 1.01])
    assert not _admits(m, [0.0, -0.1, 1.0])  # pushed back: disengaged
    assert not _admits(m, [0.0, 0.0, -0.1])  # no adhesion without load
    assert _admits(m, [0.0, 0.0, 1.0])  # pressing is an ordinary contact
    assert not _admits(m, [0.0, 3.1, 0.0])  # over the toe's load
    assert not _admits(m, [1.0, 2.0, 0.0])  # outside the lateral cone (tan 20 deg * 2 = 0.73)
    with pytest.raises(ValueError, match="beta_deg"):
        C.Microspine(beta_deg=95.0)


@pytest.mark.parametrize(
    "limit",
    [
        gj.DirectionalAdhesion(0.8, 17.0, 2.5),
        gj.DirectionalAdhesion(1.0, 25.0, 3.0, fn_max=6.0),
        gj.Coulomb(0.6, facets=6),
        gj.Coulomb(0.5, fn_max=4.0),
        gj.Unilateral(),
        gj.Unilateral(3.0),
        gj.Microspine(),
        gj.Microspine(fn_max=2.0),
        gj.PolyhedralLimit(np.array([[0.0, 1.0, 0.5], [0.0, 0.0, 1.0]]), np.array([0.0, -1.0])),
    ],
    ids=lambda lim: type(lim).__name__,
)
def test_host_rows_equal_the_traced_rows(limit):
    # limit_rows computes a concrete model's rows in numpy (rows(xp=numpy)); reference: the same
    # rows() traced under jit, as every solve under grad computes them. Tolerance: one ulp of
    # the rows (XLA's tan against numpy's).
    host = C.limit_rows(limit)
    assert all(isinstance(x, np.ndarray) for x in host)
    traced = jax.jit(lambda lim: lim.rows())(limit)
    for h, t in zip(host, traced, strict=True):
        np.testing.assert_allclose(h, np.asarray(t), rtol=2.3e-16, atol=0)


def test_mixed_models_scene_against_highs():
    # Two adhesive front feet, two microspine rear toes, a Coulomb pad and a unilateral tail on a wall.
    g = np.array([0.0, -1.0, 0.0])
    feet = [
        ([0.08, 0.14, -0.02], TABLE_I_25),
        ([-0.08, 0.14, -0.02], TABLE_I_25),
        ([-0.08, -0.14, -0.02], C.Microspine()),
        ([0.08, -0.14, -0.02], C.Microspine()),
        ([0.0, 0.0, -0.02], C.Coulomb(0.6, facets=6, fn_max=5.0)),
    ]
    cs = [scene.contact(lim, pos, name=f"c{i}") for i, (pos, lim) in enumerate(feet)]
    cs.append(scene.contact(C.Unilateral(), [0.0, -0.47, -0.02], name="tail"))
    sc = scene.Scene(tuple(cs), g, 0.45)
    sol = gj.solve_scene(sc)
    ref = reference.lp_scene(sc).margin
    _in_gap(float(sol.margin), ref, float(sol.gap_bound))
    # The solution's forces satisfy each contact's rows with slack >= margin (the definition).
    for j, c in enumerate(sc.contacts):
        A, p = np.asarray(c.A), np.asarray(c.p)
        dist = (A @ np.asarray(sol.forces[j]) - p) / np.linalg.norm(A, axis=1)
        assert dist.min() >= float(sol.lower) - 1e-9


# ----------------------------------------------------------------------------
# Bad scenes fail before any solve, naming the field.


def _bad(sc, match):
    with pytest.raises(ValueError, match=match):
        gj.solve_scene(sc)


def test_bad_scenes_are_named():
    sc = corner_scene(90.0)
    c0 = sc.contacts[0]

    def swap(**kw):
        return sc.replace(contacts=(c0.replace(**kw),) + sc.contacts[1:])

    _bad(swap(rotation=np.diag([1.0, 1.0, -1.0])), r"contacts\[0\].*rotation must be a rotation")
    _bad(swap(rotation=2.0 * np.eye(3)), r"rotation must be a rotation")
    _bad(swap(A=np.zeros((0, 3)), p=np.zeros(0), margin_rows=()), r"contacts\[0\].*has no rows")
    _bad(swap(basis=np.zeros((2, 2))), r"basis \(force_basis\) must have shape")
    _bad(swap(position=np.array([np.nan, 0.0, 0.0])), r"contacts\[0\].*position must be finite")
    _bad(sc.replace(gravity=np.array([0.0, -2.0, 0.0])), "gravity must be a unit vector")
    _bad(sc.replace(mass=-1.0), "mass must be > 0")
    # Two unilateral points cannot balance a sideways load: rank.
    two = scene.Scene(
        (scene.contact(C.Unilateral(), [0.1, 0, -0.02]), scene.contact(C.Unilateral(), [-0.1, 0, -0.02])),
        np.array([0.0, 0.0, -1.0]),
        1.0,
    )
    _bad(two, "cannot balance every load")
    _bad(sc.replace(contacts=tuple(c.replace(margin_rows=(False,) * c.n_rows) for c in sc.contacts)), "no margin row")


@pytest.mark.full
def test_scene_file_round_trip():
    sc = scene.from_robot(gj.stickybot(), TABLE_I_25, 90.0, gj.stickybot_angles(10.0, 180.0), lateral_internal=False)
    d = scene.scene_to_dict(sc)
    back = scene.scene_from_dict(d)
    assert abs(float(gj.scene_margin(back)) - float(gj.scene_margin(sc))) <= 1e-12
    assert d["lateral_internal"] is False and d["contacts"][-1]["model"] == "unilateral"
    assert np.asarray(d["contacts"][0]["force_basis"]).shape == (3, 2)


def test_one_structure_type_keys_the_solvers_and_the_step():
    """``Scene.structure()`` is what every compilation keys on: equal for two problems of one
    shape (other numbers, batches), different where a row flag or a basis differs, and the same
    object the step's planner (``gait``) builds for its samples' scenes."""
    from gecko_jax.analyses import _step_qp
    from gecko_jax.model import statics

    angles = np.asarray(gj.stickybot_angles(0.0, 180.0))
    s1 = scene.from_robot(gj.stickybot(), TABLE_I_25, 30.0, angles)
    big = gj.stickybot(mass=2.0, foot_positions=2.0 * np.asarray(gj.stickybot().foot_positions))
    s2 = scene.from_robot(big, TABLE_I_25.replace(alpha_deg=10.0), np.array([0.0, 120.0]), np.zeros(4))
    st = s1.structure()
    assert st == s2.structure() and hash(st) == hash(s2.structure())
    assert st.n_rows == s1.n_rows and st.mask == tuple(s1.margin_mask) and st.names[-1] == "tail"
    assert st.n_unknowns == sum(statics.contact_unknowns(c, np)[0].shape[1] for c in s1.contacts)
    support = scene.from_robot(gj.stickybot(tail_formulation="support"), TABLE_I_25, 30.0, angles)
    assert support.structure() != st and support.structure().has_hard and not st.has_hard
    fore_aft = scene.from_robot(gj.stickybot(), TABLE_I_25, 30.0, angles, lateral_internal=False).structure()
    assert fore_aft != st and not fore_aft.lateral_internal and fore_aft.n_unknowns == 4 * 2 + 1
    A, p = C.limit_rows(TABLE_I_25)
    for lat, want in ((True, st), (False, fore_aft)):
        assert _step_qp.step_structure(gj.stickybot(), np.asarray(A), np.asarray(p), lat) == want


def test_gravity_magnitude_scales_the_load_and_is_written_to_scene_files():
    # Reference: HiGHS on the scene's LP (reference.lp_scene writes b = -m G g from the scene's own
    # gravity_magnitude) and the mass-scaled Earth scene: m G' g balances like (m G' / 9.81) kg at
    # 9.81 m/s^2. 1e-7 N: the exact mode's certified tolerance.
    rb = gj.stickybot()
    base = scene.from_robot(rb, TABLE_I_25, 90.0, gj.stickybot_angles(0.0, 90.0))
    mars = base.replace(gravity_magnitude=3.71)
    exact = gj.BarrierSettings.exact()
    m_mars = float(gj.solve_scene(mars, settings=exact).margin)
    heavy = base.replace(mass=float(base.mass) * 3.71 / scene.GRAVITY)
    assert abs(m_mars - float(gj.solve_scene(heavy, settings=exact).margin)) <= 1e-7
    assert abs(m_mars - reference.lp_scene(jax.tree_util.tree_map(np.asarray, mars)).margin) <= 1e-7
    d = scene.scene_to_dict(jax.tree_util.tree_map(np.asarray, mars))
    assert d["gravity_magnitude"] == 3.71
    assert float(scene.scene_from_dict(d).gravity_magnitude) == 3.71
    del d["gravity_magnitude"]  # a file written before the field: Earth's
    assert float(scene.scene_from_dict(d).gravity_magnitude) == scene.GRAVITY
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(ValueError, match="scene.gravity_magnitude"):
            check_scene(base.replace(gravity_magnitude=bad))


def test_cable_contacts_pull_along_their_cable_only():
    from gecko_jax.model import cables, statics

    c = cables.cable_contact([0.5, 0.5, 0.5], [1.5, 1.5, 1.5], 30.0, strength=25.0, name="c")
    R = np.asarray(c.rotation)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R[:, 2], np.ones(3) / np.sqrt(3), atol=1e-12)  # N toward the anchor
    np.testing.assert_array_equal(np.asarray(c.p), [0.0, -30.0, -25.0])
    assert c.q == 1 and c.margin_rows == (True, False, True) and c.model == cables.CABLE_MODEL
    s = cables.reachbot_scene()
    W, b = (np.asarray(x) for x in statics.scene_equilibrium(s, xp=np))
    np.testing.assert_allclose(b, [0.0, 0.0, 10.4 * 3.71], atol=1e-12)  # the cables lift its weight on Mars
    np.testing.assert_allclose(W, np.stack([np.asarray(x.rotation)[:, 2] for x in s.contacts], 1), atol=1e-12)
    for kw, match in (
        (dict(position=[0, 0, 0], anchor=[0, 0, 0], t_max=1.0), "must differ"),
        (dict(position=[0, 0, 0], anchor=[1, 0, 0], t_max=-1.0), "t_max must be finite and > 0"),
        (dict(position=[0, 0], anchor=[1, 0, 0], t_max=1.0), "must be 3 numbers"),
    ):
        with pytest.raises(ValueError, match=match):
            cables.cable_contact(**kw)
