"""Moving (``gecko_jax.analyses.motion``): the gravito-inertial margin, feasible accelerations, TOPP.

References and tolerances:

* the margin of a moving body: HiGHS (``reference.lp_scene``) on the scene whose wrench the test
  writes from Newton-Euler itself (``m a``, ``I alpha + omega x (I omega)`` in numpy): 1e-6 N
  (the exact mode's certified tolerance 1e-7 N plus rounding); zero rates: today's margin,
  identical; the step's load (``omega = alpha = 0``, the d'Alembert force folded into gravity as
  ``gait`` and ``risk.step_contingency`` do): the same margin to 1e-9 N;
* the acceleration support function: HiGHS' load LP (``reference.lp_load``) with the wrench
  ``(m d_a, I d_alpha)`` written in the test: 1e-6 in m/s^2 or rad/s^2 (relative to a value of
  order 10: the load LP's certified tolerance); the linear case: ``capacity``'s
  ``"acceleration"`` kind, 1e-9;
* the ball: every one of 200 random directions' HiGHS support value is >= the certified lower
  radius (the ball lies inside), and the upper radius is a support value HiGHS confirms, 1e-6;
* TOPP: toppra 0.6 (``TOPPRA``, seidel solver wrapper, collocation) on the same polygons' H-form
  (``LinearConstraint`` with ``a = (1, 0)``, ``b = (0, 1)``, ``F_i``, ``g_i``): the profile's
  ``sdot`` within 1e-6 1/s and the duration within 1e-6 relative (both solve the same tiny LPs
  exactly; toppra's seidel is exact to ~1e-10, its forward pass backs off by up to 1e-9);
  every grid point of the profile re-solved (exact, the wrench at its ``(u, x)``): margin >=
  floor - 1e-6 N; the outer polygons' duration <= the inner's (the optimum lies between);
* the duration's gradient: central finite differences, step 1e-5 relative: 1e-3 relative (the
  support values are exact to ~1e-9, so the difference quotient's noise is ~1e-4).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gecko_jax as gj
from gecko_jax.analyses import capacity, motion
from gecko_jax.model import scene as sc
from gecko_jax.solve import reference

EXACT = gj.BarrierSettings.exact()
INERTIA = motion.STICKYBOT_INERTIA
WALL_R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # world from body, on a wall


def _np(scene):
    return jax.tree_util.tree_map(lambda x: np.asarray(x, float), scene)


def _stickybot(incline=90.0):
    return sc.from_robot(gj.stickybot(), gj.DirectionalAdhesion(1.0, 25.0, 3.0), incline, [0.0, 0.0, 180.0, 180.0])


def _newton_euler(m, inertia, a, w, al):
    return np.concatenate([m * np.asarray(a), inertia @ al + np.cross(w, inertia @ w)])


def test_static_limit_and_the_steps_load_are_todays_margin():
    scene = _stickybot(110.0)
    base = float(gj.solve_scene(scene, settings=EXACT).margin)
    assert float(motion.motion_margin(scene, INERTIA, settings=EXACT).margin) == base
    # The step's load: m a folded into gravity (gait, risk.step_contingency) against the inertial leaf.
    a = np.array([0.0, 0.4, -0.2])
    g = np.asarray(scene.gravity) - a / sc.GRAVITY
    folded = scene.replace(gravity=g / np.linalg.norm(g), gravity_magnitude=sc.GRAVITY * np.linalg.norm(g))
    want = float(gj.solve_scene(folded, settings=EXACT).margin)
    assert abs(float(motion.motion_margin(scene, INERTIA, a=a, settings=EXACT).margin) - want) < 1e-9


def test_moving_margin_against_highs_with_the_wrench_from_newton_euler():
    rng = np.random.default_rng(3)
    scenes, want = [], []
    for incline in (45.0, 90.0, 120.0):
        for _ in range(3):
            a, w, al = rng.normal(0, 0.5, 3), rng.normal(0, 2.0, 3), rng.normal(0, 5.0, 3)
            one = _np(_stickybot(incline))
            hand = one.replace(inertial=_newton_euler(0.45, INERTIA, a, w, al))
            want.append(reference.lp_scene(hand).margin)
            scenes.append((one, a, w, al))
    got = [float(motion.motion_margin(s, INERTIA, a, w, al, settings=EXACT).margin) for s, a, w, al in scenes]
    assert np.max(np.abs(np.array(got) - np.array(want))) < 1e-6
    # Batched over states: one solve of the stacked states.
    A = np.stack([a for _, a, _, _ in scenes[:3]])
    batch = motion.motion_margin(scenes[0][0], INERTIA, A, settings=EXACT)
    for i in range(3):
        single = motion.motion_margin(scenes[0][0], INERTIA, A[i], settings=EXACT).margin
        assert abs(float(batch.margin[i]) - float(single)) < 1e-9


def test_acceleration_support_against_highs():
    scene = _stickybot(90.0)
    one = _np(scene)
    rng = np.random.default_rng(0)
    D = np.concatenate([np.eye(6), rng.normal(size=(4, 6))])
    sol = motion.accel_capacity(scene, INERTIA, D, floor=0.05)
    for d, v in zip(D, np.asarray(sol.value), strict=True):
        u = d / np.linalg.norm(d)
        w = np.concatenate([0.45 * u[:3], INERTIA @ u[3:]])
        cap = 1e3 * sc.GRAVITY
        ref = reference.lp_load(one, [w], [1.0], [(None, cap)], 0.05).value
        if np.isinf(v):  # unbounded up to the cap: HiGHS stops at the cap too
            assert ref == pytest.approx(cap)
        else:
            assert abs(v - ref) < 1e-6 * max(1.0, abs(ref)), (d, v, ref)
    lin = capacity.capacity(scene, "acceleration", direction=[0.0, 1.0, 0.0], floor=0.05).value
    assert abs(float(sol.value[1]) - float(lin)) < 1e-9


def test_ball_is_inside_and_tight_by_highs():
    scene = _stickybot(90.0)
    one = _np(scene)
    ball = motion.accel_ball(scene, INERTIA, floor=0.05)
    assert ball.status == "ok" and 0 < ball.lower <= ball.upper <= ball.lower * 1.02 + 1e-12
    rng = np.random.default_rng(1)
    for u in rng.normal(size=(200, 3)):
        u /= np.linalg.norm(u)
        h = reference.lp_load(one, [np.concatenate([0.45 * u, np.zeros(3)])], [1.0], [(None, 1e4)], 0.05).value
        assert h >= ball.lower - 1e-6
    u = ball.direction
    h = reference.lp_load(one, [np.concatenate([0.45 * u, np.zeros(3)])], [1.0], [(None, 1e4)], 0.05).value
    assert abs(h - ball.upper) < 1e-6


def test_slice_against_highs():
    scene = _stickybot(90.0)
    axes = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])  # up-slope, yaw
    sl = motion.accel_slice(scene, INERTIA, axes, [-50.0, 50.0, -200.0, 200.0], floor=0.05)
    assert sl.status == "ok" and sl.plane is None
    one = _np(scene)
    wrench = [np.concatenate([0.45 * ax[:3], INERTIA @ ax[3:]]) for ax in axes]
    for u, lo in zip(sl.directions, sl.support_lower, strict=True):
        ref = reference.lp_load(one, wrench, u, [(-50.0, 50.0), (-200.0, 200.0)], 0.05).value
        assert abs(lo - ref) < 1e-6 * max(1.0, abs(ref))


# ----------------------------------------------------------------------------
# The fastest safe motion.


def _yaw_path(n):
    """StickyBot turning 90 deg in place on the wall, its stance fixed in the world."""
    world = sc.rotate_scene(_stickybot(90.0), WALL_R)

    def pose(s):
        c, t = jnp.cos(jnp.pi / 2 * s), jnp.sin(jnp.pi / 2 * s)
        Rz = jnp.array([[c, -t, 0.0], [t, c, 0.0], [0.0, 0.0, 1.0]])
        return jnp.zeros(3) + 0.0 * s, jnp.asarray(WALL_R) @ Rz

    return motion.body_path(pose, [(1.0, world)], np.linspace(0.0, 1.0, n), 0.45, INERTIA)


@pytest.fixture(scope="module")
def yaw():
    path = _yaw_path(16)
    polys = motion.path_polygons(path, floor=0.1, u_max=200.0, x_max=400.0)
    return path, polys


class _PolygonConstraint:
    """toppra's canonical linear constraint on (u, x) given as polygons' H-form per grid point."""

    @staticmethod
    def make(G, h):
        import toppra.constraint as tc

        class C(tc.LinearConstraint):
            def __init__(self):
                super().__init__()
                self.identical = False
                self.discretization_type = tc.DiscretizationType.Collocation

            def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
                n = len(gridpoints)
                a = np.tile([1.0, 0.0], (n, 1))
                b = np.tile([0.0, 1.0], (n, 1))
                return a, b, np.zeros((n, 2)), G, h, None, None

        return C()


def test_topp_against_toppra_and_every_point_holds_the_floor(yaw):
    import toppra
    import toppra.algorithm

    path, polys = yaw
    s = np.asarray(path.s)
    assert all(p.status == "ok" for p in polys)
    ours = motion.topp([p.inner for p in polys], s)
    outer = motion.topp([p.outer for p in polys], s)
    # The outer polygons contain the inner ones: a shorter (or equal) duration; here they agree to the
    # support values' certified tolerance (~1e-9), so to 1e-8 relative.
    assert bool(ours.feasible) and float(outer.duration) <= float(ours.duration) * (1 + 1e-8)
    k = max(len(p.inner) for p in polys)
    Gh = [motion.h_form(p.inner, k) for p in polys]
    G, h = np.stack([g for g, _ in Gh]), np.stack([x for _, x in Gh])
    ta_path = toppra.SplineInterpolator(s, np.zeros((len(s), 1)))
    inst = toppra.algorithm.TOPPRA([_PolygonConstraint.make(G, h)], ta_path, gridpoints=s, solver_wrapper="seidel")
    _, sd, _ = inst.compute_parameterization(0.0, 0.0)
    assert np.max(np.abs(sd - np.asarray(ours.sdot))) < 1e-6
    ta_duration = np.sum(2 * np.diff(s) / (sd[:-1] + sd[1:]))
    assert abs(ta_duration - float(ours.duration)) < 1e-6 * ta_duration
    # Re-solve every grid point at the state the profile puts there.
    u = np.concatenate([np.asarray(ours.u), [0.0]])
    x = np.asarray(ours.x)
    for i, scene in enumerate(path.scenes):
        w = u[i] * np.asarray(path.w_u[i]) + x[i] * np.asarray(path.w_x[i])
        m = float(gj.solve_scene(scene.replace(inertial=w), settings=EXACT).margin)
        assert m >= 0.1 - 1e-6, (i, m)


def test_topp_recursion_on_a_closed_form():
    """A constant box |u| <= 1, x <= 1 on s in [0, 1]: accelerate, cruise, brake (bang-bang):
    x = 2 s up to x = 1 at s = 0.5 ... the closed form x(s) = min(2 s, 1, 2 (1 - s)), duration 2 s."""
    s = np.linspace(0.0, 1.0, 401)
    box = np.array([[-1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [-1.0, 1.0]])
    prof = motion.topp([box] * len(s), s)
    want = np.minimum(np.minimum(2 * s, 1.0), 2 * (1 - s))
    assert np.max(np.abs(np.asarray(prof.x) - want)) < 1e-9
    # Duration 2 s (1 s up, 1 s down), exactly on the grid too: with x = 2 s each interval's
    # 2 ds / (sqrt(x_i) + sqrt(x_i+1)) is sqrt(x_i+1) - sqrt(x_i), so the sum telescopes.
    assert abs(float(prof.duration) - 2.0) < 1e-9


@pytest.mark.full
def test_duration_gradient_against_finite_differences():
    path = _yaw_path(12)

    def duration(scale, dx):
        scenes = tuple(
            s.replace(
                mass=s.mass * scale,
                contacts=tuple(
                    c.replace(position=c.position + jnp.array([dx, 0.0, 0.0])) if c.name == "foot3" else c
                    for c in s.contacts
                ),
            )
            for s in path.scenes
        )
        p2 = path.replace(scenes=scenes, w_u=path.w_u * scale, w_x=path.w_x * scale)
        return motion.path_duration(p2, 16, floor=0.1, u_max=200.0, x_max=400.0).duration

    g_scale, g_dx = jax.grad(duration, argnums=(0, 1))(1.0, 0.0)
    e = 1e-5
    fd_scale = (duration(1 + e, 0.0) - duration(1 - e, 0.0)) / (2 * e)
    fd_dx = (duration(1.0, e) - duration(1.0, -e)) / (2 * e)
    assert abs(float(g_scale) - float(fd_scale)) < 1e-3 * abs(float(fd_scale))
    assert abs(float(g_dx) - float(fd_dx)) < 1e-3 * max(abs(float(fd_dx)), 1e-3)


def test_bad_input_is_named():
    scene = _stickybot()
    with pytest.raises(ValueError, match="positive definite"):
        motion.check_inertia(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="symmetric"):
        motion.check_inertia(np.array([[1.0, 0.5, 0], [0, 1.0, 0], [0, 0, 1.0]]))
    with pytest.raises(ValueError, match="triangle"):
        motion.check_inertia(np.diag([1.0, 1.0, 3.0]))
    with pytest.raises(ValueError, match="shape"):
        motion.moving_scene(scene, INERTIA, a=[1.0, 2.0])
    with pytest.raises(ValueError, match="floor"):
        motion.accel_capacity(scene, INERTIA, [1, 0, 0, 0, 0, 0], floor=-0.1)
    world = sc.rotate_scene(scene, WALL_R)

    def nan_pose(s):
        return jnp.array([jnp.nan, 0.0, 0.0]) + s, jnp.asarray(WALL_R)

    with pytest.raises(ValueError, match="not finite"):
        motion.body_path(nan_pose, [(1.0, world)], np.linspace(0, 1, 4), 0.45, INERTIA)
    with pytest.raises(ValueError, match="N >= 2"):
        motion.body_path(nan_pose, [(1.0, world)], np.array([0.0]), 0.45, INERTIA)

    def jump(s):
        return jnp.where(s > 0.5, 0.3, 0.0) * jnp.array([0.0, 0.0, 1.0]), jnp.asarray(WALL_R)

    with pytest.raises(ValueError, match="jumps"):
        motion.body_path(jump, [(1.0, world)], np.linspace(0, 1, 8), 0.45, INERTIA)
    with pytest.raises(ValueError, match="x_end"):
        motion.topp([np.eye(2)] * 3, [0.0, 0.5, 1.0], x_end=-1.0)
    hand = _np(scene).replace(inertial=np.array([0.0, 0.0, 0.0, 0.0, 0.0, np.nan]))
    with pytest.raises(ValueError, match="inertial"):
        gj.solve_scene(hand)


def test_motion_config_errors_are_named():
    from helpers import compose_config

    from gecko_sweeps.schema import ConfigError

    for override, match in [
        ("experiment.motion.floor=-1", "floor must be >= 0"),
        ("experiment.motion.grid_points=1", "grid_points must be >= 2"),
        ("experiment.motion.inertia_box=[0.1,0.2]", "inertia_box"),
        ("experiment.motion.turn_deg=0", "turn_deg"),
    ]:
        with pytest.raises(ConfigError, match=match):
            compose_config(["experiment=yaw_turn", override])


@pytest.mark.full
def test_motion_experiments_write_documented_files(tmp_path):
    """'accel', 'transition' and 'yaw_turn' end to end (small), motion.json re-checked from the file
    alone: each acceleration case by HiGHS' load LP with the wrench written from its scene, inertia
    and direction; each path point by HiGHS on its scene with the wrench written from its mass,
    inertia and body state (Newton-Euler): the point's margin within 1e-6 N, and >= floor - 1e-6 N."""
    import json

    from helpers import compose_config

    from gecko_sweeps.run import run_experiment

    small = ["solver.progress=false", f"out_dir={tmp_path}", "experiment.motion.grid_points=13"]
    for kind, extra in [
        ("accel", ["experiment.motion.inclines.step=45", "experiment.motion.slice_inclines_deg=[90]"]),
        ("transition", []),
        ("yaw_turn", []),
    ]:
        s = run_experiment(compose_config([f"experiment={kind}", *small, *extra]), str(tmp_path / kind))
        assert s["statement"]
    data = json.load(open(tmp_path / "motion.json"))
    assert set(data["curves"]) == {"accel", "transition", "yaw_turn"} and (tmp_path / "motion.png").exists()
    paths = [c for c in data["cases"] if "points" in c]
    accels = [c for c in data["cases"] if "points" not in c]
    assert {c["name"] for c in paths} == {"transition_floor_to_wall", "transition_wall_to_ceiling", "yaw_turn_wall"}
    for c in accels:
        scene = sc.scene_from_dict(c["scene"])
        J = np.asarray(c["inertia"])
        lin = np.asarray(c.get("direction", [0.0, 0.0, 0.0]), float)
        ang = np.asarray(c.get("angular_direction", [0.0, 0.0, 0.0]), float)
        w = np.concatenate([float(scene.mass) * lin, J @ ang])
        ref = reference.lp_load(scene, [w], [1.0], [(None, 1e3 * sc.GRAVITY)], c["floor"]).value
        if c["value"] is None:
            assert not np.isfinite(ref) or ref == pytest.approx(1e3 * sc.GRAVITY)
        else:
            assert abs(c["value"] - ref) < 1e-6 * max(1.0, abs(ref)), c["name"]
    checked = 0
    for c in paths:
        if c["duration"] is None:
            assert c["name"] == "transition_wall_to_ceiling"  # no speed holds: the stance fails at rest
            continue
        assert c["duration_lower"] <= c["duration"] * (1 + 1e-8)
        J = np.asarray(c["inertia"])
        for pt in c["points"]:
            scene = sc.scene_from_dict(pt["scene"])
            w = _newton_euler(c["mass"], J, pt["a"], np.asarray(pt["omega"]), np.asarray(pt["alpha"]))
            ref = reference.lp_scene(scene.replace(inertial=w)).margin
            assert abs(ref - pt["margin"]) < 1e-6 and ref >= c["floor"] - 1e-6
            checked += 1
        # The duration from the file's own profile: sum of 2 ds / (sdot_i + sdot_i+1).
        s_, sd = np.asarray(c["s"]), np.asarray(c["sdot"])
        assert abs(np.sum(2 * np.diff(s_) / (sd[:-1] + sd[1:])) - c["duration"]) < 1e-9 * c["duration"]
    assert checked >= 26


def test_moving_margin_gradient_in_the_state_against_finite_differences():
    """d margin / d (a, omega, alpha) of the smoothed margin: central differences, step 1e-5; the
    smoothed margin is smooth, so the difference quotient's error is O(h^2) plus the solve's ~1e-9
    noise / h: 1e-4 relative to the gradient's size."""
    scene = _stickybot(100.0)
    state = jnp.array([0.2, 0.3, -0.1, 0.5, -0.3, 1.5, 2.0, -1.0, 3.0])

    def margin(x):
        return motion.motion_margin(scene, INERTIA, x[:3], x[3:6], x[6:]).margin

    g = np.asarray(jax.grad(margin)(state))
    e = 1e-5
    fd = np.array([(margin(state + e * np.eye(9)[k]) - margin(state - e * np.eye(9)[k])) / (2 * e) for k in range(9)])
    assert np.max(np.abs(g - fd)) < 1e-4 * max(1.0, np.max(np.abs(fd)))
