"""Actuated legs (gecko_jax.model.legs, gecko_jax.model.urdf): kinematics against yourdfpy and finite differences,
torque rows against HiGHS with the rows written from the Jacobians, gradients against finite
differences, bad input named before any solve, and the three experiments end to end (full tier)."""

import functools
import json
import os

import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yourdfpy
from helpers import compose_config
from hypothesis import given, settings

import gecko_jax as gj
from gecko_jax.model import legs, urdf
from gecko_jax.model import scene as sc
from gecko_jax.solve import reference

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ROBOTS = os.path.join(ROOT, "configs", "robot")
STICKY = os.path.join(ROBOTS, "stickybot_legs.urdf")
STICKY_FEET = ["fr_foot", "fl_foot", "rl_foot", "rr_foot"]
HEX = os.path.join(ROBOTS, "hexapod_legs.urdf")
HEX_FEET = ["fr_foot", "fl_foot", "ml_foot", "mr_foot", "rr_foot", "rl_foot"]
PADS = gj.DirectionalAdhesion(1.0, 25.0, 15.0)
# One batch shape for every solve here, so that the tests share their compilations (one worker: xdist group).
INCLINES = np.array([0.0, 90.0, 150.0])
EXACT = gj.BarrierSettings.exact()
# The exact solve and HiGHS both hold the LP to ~1e-9 N (HiGHS' default feasibility tolerance 1e-7 on
# the scaled rows); 1e-7 N bounds what they may disagree by.
EXACT_TOL = 1e-7

pytestmark = pytest.mark.xdist_group("legs")


@pytest.fixture(scope="module")
def sticky():
    return urdf.load_urdf(STICKY, STICKY_FEET, tail="tail_tip")


def _flat(robot, q):
    return np.concatenate([np.asarray(x) for x in q])


def _split(robot, v):
    return tuple(np.split(np.asarray(v), np.cumsum([leg.n_joints for leg in robot.legs])[:-1]))


def _highs(robot, q, scene):
    """HiGHS with the scene's torque rows rebuilt from the Jacobians (reference.lp_actuated_scene)."""
    one = jax.tree_util.tree_map(np.asarray, scene)
    return reference.lp_actuated_scene(one, legs.jacobians(robot, q), [leg.tau_max for leg in robot.legs]).margin


# ----------------------------------------------------------------------------
# Kinematics and the URDF.


@pytest.mark.parametrize("path,feet", [(STICKY, STICKY_FEET), (HEX, HEX_FEET)], ids=["stickybot_legs", "hexapod_legs"])
def test_forward_kinematics_and_com_equal_yourdfpy(path, feet):
    """Reference: yourdfpy's own scene-graph transforms (and its inertials for the COM), at 5 random postures;
    tolerance 1e-12 m (both are float64 products of a few 4x4 transforms)."""
    robot = urdf.load_urdf(path, feet, tail="tail_tip")
    model = yourdfpy.URDF.load(path, load_meshes=False)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = tuple(rng.uniform(np.maximum(leg.lower, -1.0), np.minimum(leg.upper, 1.0)) for leg in robot.legs)
        model.update_cfg(
            {n: v for leg, qi in zip(robot.legs, q, strict=False) for n, v in zip(leg.joint_names, qi, strict=False)}
        )
        ref = np.stack([model.get_transform(f)[:3, 3] for f in feet])
        np.testing.assert_allclose(legs.foot_positions(robot, q), ref, atol=1e-12)
        M, S = 0.0, np.zeros(3)
        for lk in model.robot.links:
            if lk.inertial is not None:
                T = model.get_transform(lk.name) @ lk.inertial.origin
                M, S = M + lk.inertial.mass, S + lk.inertial.mass * T[:3, 3]
        np.testing.assert_allclose(legs.center_of_mass(robot, q), S / M, atol=1e-12)
        assert abs(float(legs.total_mass(robot)) - M) <= 1e-12


def test_nominal_posture_puts_the_feet_at_table_i(sticky):
    """Reference: Table I (configs/robot/stickybot.yaml) and the paper's 0.45 kg; the URDF writes the body's
    inertial to 12 digits, so the COM sits at the root's origin to 1e-10 m."""
    q = legs.zero_posture(sticky)
    com = np.asarray(legs.center_of_mass(sticky, q))
    np.testing.assert_allclose(
        legs.foot_positions(sticky, q) - com, gj.model.robot.STICKYBOT_FOOT_POSITIONS, atol=1e-10
    )
    np.testing.assert_allclose(np.asarray(sticky.tail_position) - com, [0.0, -0.47, -0.02], atol=1e-10)
    assert abs(float(legs.total_mass(sticky)) - 0.45) <= 1e-12
    assert all(leg.n_joints == 3 for leg in sticky.legs)
    np.testing.assert_array_equal([leg.tau_max for leg in sticky.legs], 0.176)


@functools.lru_cache(maxsize=1)
def _sticky_and_model():
    return urdf.load_urdf(STICKY, STICKY_FEET, tail="tail_tip"), yourdfpy.URDF.load(STICKY, load_meshes=False)


_FK = jax.jit(legs.foot_positions)
_JAC = jax.jit(legs.jacobians)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(-0.9, 0.9), min_size=12, max_size=12))
def test_jacobian_equals_finite_differences_of_kinematics(qv):
    """Law for every posture in the limits: J = d p_foot / d q. References: central differences of the
    forward kinematics (h = 1e-6 rad: truncation h^2 |d3p/dq3| ~ 1e-13 m, rounding 1e-16 / h ~ 1e-10)
    and of yourdfpy's kinematics (first leg), tolerance 1e-8 m/rad."""
    robot, model = _sticky_and_model()
    q = tuple(jnp.asarray(x) for x in _split(robot, qv))
    Js = _JAC(robot, q)
    h = 1e-6
    for i, (leg, J) in enumerate(zip(robot.legs, Js, strict=False)):
        for k in range(leg.n_joints):
            e = jnp.zeros(leg.n_joints).at[k].set(h)
            qp = q[:i] + (q[i] + e,) + q[i + 1 :]
            qm = q[:i] + (q[i] - e,) + q[i + 1 :]
            fd = (_FK(robot, qp)[i] - _FK(robot, qm)[i]) / (2 * h)
            np.testing.assert_allclose(J[:, k], fd, atol=1e-8)
    leg, J = robot.legs[0], Js[0]
    cfg = {n: float(v) for lg, qi in zip(robot.legs, q, strict=False) for n, v in zip(lg.joint_names, qi, strict=False)}
    for k, name in enumerate(leg.joint_names):
        pts = []
        for s in (h, -h):
            model.update_cfg({**cfg, name: cfg[name] + s})
            pts.append(model.get_transform(leg.foot)[:3, 3])
        np.testing.assert_allclose(J[:, k], (pts[0] - pts[1]) / (2 * h), atol=1e-8)


def test_inverse_kinematics_reaches_its_targets_and_names_an_unreachable_foot(sticky):
    """Reference: the forward kinematics (residual <= 1e-10 m, the IK's stopping rule)."""
    q0 = legs.zero_posture(sticky)
    t = np.asarray(legs.foot_positions(sticky, q0)).copy()
    t[:, 2] = -0.028
    q = legs.inverse_kinematics(sticky, t)
    np.testing.assert_allclose(legs.foot_positions(sticky, q), t, atol=1e-10)
    legs.check_posture(sticky, q)
    t[2, 2] = -0.2
    with pytest.raises(ValueError, match=r"targets\[2\]: foot 'rl_foot' cannot reach"):
        legs.inverse_kinematics(sticky, t)


# ----------------------------------------------------------------------------
# Torque rows in the margin.


def _scene(robot, q, incline, rear, **kw):
    return legs.leg_scene(robot, q, PADS, incline, gj.stickybot_angles(0.0, rear), **kw)


def _bent(robot):
    return _split(robot, np.tile([0.2, -0.15, 0.1], 4))


def _both_rears(robot, q, settings):
    """Three inclines x rear aligned and reversed in one batch (one compilation per settings)."""
    scene = legs.leg_scene(robot, q, PADS, INCLINES, gj.stickybot_angles(0.0, np.array([[0.0], [180.0]])))
    return scene, gj.solve_scene(scene, settings=settings)


def test_torque_rows_against_highs_with_rows_from_the_jacobians(sticky):
    """Reference: HiGHS on the pads' rows plus |J_k . F| <= tau_max written in the body frame from the
    Jacobians (reference.torque_body_rows), at 3 inclines x 2 rear settings and a bent posture.
    Exact mode, within 1e-7 N."""
    q = _bent(sticky)
    scene, ex = _both_rears(sticky, q, EXACT)
    assert np.all(ex.converged)
    flat = sc.broadcast_flat(scene, sc.batch_shape(scene))
    for i, m in enumerate(np.ravel(ex.margin)):
        assert abs(float(m) - _highs(sticky, q, sc.take(flat, i))) <= EXACT_TOL


@pytest.mark.full
def test_smoothed_margin_with_torque_rows_within_its_gap_of_highs(sticky):
    """Reference: HiGHS as above; the smoothed margin lies in [d* - gap bound, d*] (1e-9 N of rounding)."""
    q = _bent(sticky)
    scene, sm = _both_rears(sticky, q, gj.BarrierSettings())
    assert np.all(sm.converged)
    flat = sc.broadcast_flat(scene, sc.batch_shape(scene))
    for i, (m, gap) in enumerate(zip(np.ravel(sm.margin), np.ravel(sm.gap_bound), strict=True)):
        ref = _highs(sticky, q, sc.take(flat, i))
        assert ref - float(gap) - 1e-9 <= float(m) <= ref + 1e-9


def test_a_shrinking_joint_limit_takes_the_margin_to_its_row(sticky):
    """One knee's limit shrinking below what the pads allow: the margin falls to that joint's row.
    Reference: the row's own geometry: its two sides give d <= tau_k / |J_k|, with equality when the
    foot's force can be turned off the knee (J_k . F = 0), which the other rows here allow; so the
    margin equals tau_k / |J_k| and the row's distance equals the margin, both to 1e-7 N (exact mode)."""
    q = legs.zero_posture(sticky)
    # N m; tau / |J_knee| = 0.14 .. 0.018 N, below the pads' 0.16 N. Six points: the batch shape of
    # _both_rears, so that this solve reuses its compilation.
    taus = np.array([0.004, 0.003, 0.002, 0.0015, 0.001, 0.0005])
    knee = np.stack([np.full(6, 0.176), np.full(6, 0.176), taus], -1).reshape(2, 3, 3)
    small = legs.with_tau_max(sticky, [knee] + [np.full(3, 0.176)] * 3)
    s = gj.solve_scene(_scene(small, q, np.full((2, 3), 90.0), 180.0), settings=EXACT)
    J = np.asarray(legs.jacobians(sticky, q)[0])
    dist = np.asarray(legs.torque_distances(small, q, s.forces_body)[0])[..., 2]
    np.testing.assert_allclose(np.ravel(s.margin), taus / np.linalg.norm(J[:, 2]), atol=EXACT_TOL)
    np.testing.assert_allclose(dist, s.margin, atol=EXACT_TOL)


@pytest.mark.full
def test_huge_torque_limits_give_todays_margin(sticky):
    """Reference: today's scene (from_robot at the same contacts, no torque rows), exact mode to 1e-7 N."""
    q = legs.zero_posture(sticky)
    plain = legs.robot_at(sticky, q)
    today = gj.solve_scene(sc.from_robot(plain, PADS, INCLINES, gj.stickybot_angles(0.0, 180.0)), settings=EXACT)
    big = legs.with_tau_max(sticky, [np.full(3, 1e3)] * 4)
    sol = gj.solve_scene(_scene(big, q, INCLINES, 180.0), settings=EXACT)
    np.testing.assert_allclose(sol.margin, today.margin, atol=EXACT_TOL)


@pytest.mark.full
def test_gradients_wrt_posture_links_and_limits_match_finite_differences(sticky):
    """Reference: central differences of the smoothed margin (h = 1e-5 in rad, m and N m; the barrier's
    margin is smooth, truncation ~h^2 * 1e2 ~ 1e-8), tolerance 2e-6 (rounding 1e-12 / h ~ 1e-7 of
    the interior point's 1e-12 stopping rule). Link lengths: the hip-to-knee offset of every leg."""
    ang = gj.stickybot_angles(0.0, 180.0)
    q0 = np.tile([0.1, 0.1, -0.1], 4)
    t0 = np.full(12, 0.176)
    s0 = 1.0

    def margin(qv, tv, s):
        robot = legs.with_tau_max(sticky, list(jnp.split(tv, 4)))
        robot = robot.replace(
            legs=tuple(leg.replace(origin_xyz=jnp.asarray(leg.origin_xyz).at[2].multiply(s)) for leg in robot.legs)
        )
        return gj.scene_margin(legs.leg_scene(robot, list(jnp.split(qv, 4)), PADS, 90.0, ang))

    gq, gt, gs = jax.grad(margin, argnums=(0, 1, 2))(jnp.asarray(q0), jnp.asarray(t0), s0)
    h = 1e-5
    for k in (0, 1, 2, 5, 7, 11):
        e = np.zeros(12)
        e[k] = h
        fdq = (margin(q0 + e, t0, s0) - margin(q0 - e, t0, s0)) / (2 * h)
        fdt = (margin(q0, t0 + e, s0) - margin(q0, t0 - e, s0)) / (2 * h)
        assert abs(float(gq[k]) - float(fdq)) <= 2e-6
        assert abs(float(gt[k]) - float(fdt)) <= 2e-6
    fds = (margin(q0, t0, s0 + h) - margin(q0, t0, s0 - h)) / (2 * h)
    assert abs(float(gs) - float(fds)) <= 2e-6
    assert float(jnp.max(gt)) > 0.1  # some motor limits this point: the check is not of zeros


@pytest.mark.full
def test_exact_tau_gradient_is_highs_dual(sticky):
    """Reference: the envelope theorem on HiGHS' LP. Each mirrored pair of joints (the same joint of the
    two front, or the two rear, legs) is raised together by h = 1e-4 N m: HiGHS' one-sided difference
    equals the sum of the exact margin's two gradient entries to 1e-6 (the LP value is piecewise
    linear, so the difference is exact away from a kink; HiGHS' 1e-9 N over h is 1e-5 at worst, its
    typical 1e-11 N is 1e-7). The pair, not one joint: at the symmetric optimum the dual may sit on
    either leg, so raising one alone need not lift the margin."""
    q = legs.zero_posture(sticky)

    def m(t):
        return gj.scene_margin(_scene(legs.with_tau_max(sticky, list(jnp.split(t, 4))), q, 90.0, 180.0), settings=EXACT)

    t0 = np.full(12, 0.176)
    g = np.asarray(jax.grad(m)(jnp.asarray(t0)))
    assert np.all(g >= -1e-9) and g.max() > 0.1  # a motor limits here: the check is not of zeros
    base = _highs(sticky, q, _scene(sticky, q, 90.0, 180.0))
    h = 1e-4
    for k in (0, 1, 2, 6, 7, 8):  # front legs' joints 0-2 pair with 3-5, rear 6-8 with 9-11
        tp = t0.copy()
        tp[[k, k + 3]] += h
        r1 = legs.with_tau_max(sticky, _split(sticky, tp))
        fd = (_highs(r1, q, _scene(r1, q, 90.0, 180.0)) - base) / h
        assert abs(fd - (g[k] + g[k + 3])) <= 1e-6


@pytest.mark.full
def test_motor_sizing_lp_is_the_least_budget(sticky):
    """Reference: HiGHS' one-LP optimum (reference.lp_min_torques) holds the floor at every incline when
    re-solved scene by scene (HiGHS with torque rows, 1e-7 N), and any limits 1% smaller in every joint
    do not (the optimum is tight)."""
    q = legs.zero_posture(sticky)
    incs = [0.0, 90.0, 150.0]
    point = legs.robot_at(sticky, q)
    scenes = [
        jax.tree_util.tree_map(np.asarray, sc.from_robot(point, PADS, x, gj.stickybot_angles(0.0, 180.0))) for x in incs
    ]
    Js = [np.asarray(J) for J in legs.jacobians(sticky, q)]
    opt = reference.lp_min_torques(scenes, Js, np.ones(12), 0.3)
    assert opt.status == 0
    for scale, ok in ((1.0, True), (0.99, False)):
        r = legs.with_tau_max(sticky, _split(sticky, scale * opt.tau_max))
        worst = min(_highs(r, q, _scene(r, q, x, 180.0)) for x in incs)
        assert (worst >= 0.3 - EXACT_TOL) == ok


# ----------------------------------------------------------------------------
# Bad input, named before any solve.


def test_bad_urdf_input_is_named(tmp_path):
    bad = tmp_path / "bad.urdf"
    for text in (
        "not xml <<<",
        "<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/></joint></robot>",
    ):
        bad.write_text(text)
        with pytest.raises(ValueError, match=r"urdf: .*bad\.urdf.* does not parse"):
            urdf.load_urdf(str(bad), ["a", "b", "c"])
    with pytest.raises(ValueError, match=r"urdf: no such file"):
        urdf.load_urdf(str(tmp_path / "none.urdf"), ["a", "b", "c"])
    with pytest.raises(ValueError, match=r"'toe' is not a link"):
        urdf.load_urdf(STICKY, ["fr_foot", "fl_foot", "toe"])
    text = open(STICKY).read().replace('effort="0.176"', 'effort="0"', 1)
    noeff = tmp_path / "noeffort.urdf"
    noeff.write_text(text)
    with pytest.raises(ValueError, match=r"joint 'fr_hip_yaw' has no effort limit > 0"):
        urdf.load_urdf(str(noeff), STICKY_FEET)
    r = urdf.load_urdf(str(noeff), STICKY_FEET, effort={"fr_hip_yaw": 0.3})
    assert float(r.legs[0].tau_max[0]) == 0.3
    with pytest.raises(ValueError, match=r"effort: 'elbow' is not a joint"):
        urdf.load_urdf(STICKY, STICKY_FEET, effort={"elbow": 1.0})


def test_bad_posture_is_named_before_any_solve(sticky):
    q = [np.zeros(3) for _ in range(4)]
    q[1] = np.array([0.0, 2.0, 0.0])
    with pytest.raises(ValueError, match=r"joint 'fl_hip_pitch' = \[2.0\] lies outside its limits"):
        _scene(sticky, q, 90.0, 0.0)
    q[1] = np.array([0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match=r"joint 'fl_hip_pitch' must be finite"):
        _scene(sticky, q, 90.0, 0.0)
    with pytest.raises(ValueError, match=r"needs 3 joint values"):
        _scene(sticky, [np.zeros(2)] + [np.zeros(3)] * 3, 90.0, 0.0)
    bad = legs.with_tau_max(sticky, [np.array([0.176, 0.0, 0.176])] + [np.full(3, 0.176)] * 3)
    with pytest.raises(ValueError, match=r"leg of foot 'fr_foot': tau_max must be finite and > 0 N m"):
        _scene(bad, legs.zero_posture(sticky), 90.0, 0.0)
    # The foot on a joint's axis: its torque row has no direction.
    leg = sticky.legs[0]
    onaxis = leg.replace(foot_xyz=np.zeros(3))
    with pytest.raises(ValueError, match=r"joint 'fr_knee' has a zero Jacobian column"):
        _scene(sticky.replace(legs=(onaxis,) + sticky.legs[1:]), [np.zeros(3)] * 4, 90.0, 0.0)


def test_robot_config_from_urdf_and_its_errors():

    from gecko_sweeps.schema import ConfigError

    cfg = compose_config(["robot=stickybot_legs"])
    np.testing.assert_allclose(cfg.robot.foot_positions, gj.model.robot.STICKYBOT_FOOT_POSITIONS, atol=1e-10)
    assert abs(cfg.robot.mass - 0.45) <= 1e-12
    cfg = compose_config(["robot=stickybot_legs", "+robot.posture_rad.fr_knee=0.3"])
    assert abs(cfg.robot.foot_positions[0][2] + 0.02) > 1e-3  # the knee moved the foot
    for override, match in [
        ("+robot.posture_rad.fr_knee=2.0", r"robot\.posture_rad: q: joint 'fr_knee' = \[2.0\] lies outside"),
        ("+robot.posture_rad.elbow=0.1", r"robot\.posture_rad\.elbow is not a leg joint"),
        ("robot.feet_links=[fr_foot,fl_foot,toe]", r"robot\.feet/tail: 'toe' is not a link"),
        ("robot.urdf=missing.urdf", r"robot\.urdf: no such file"),
        ("+robot.effort.fr_knee=-1", r"robot\.joint 'fr_knee' has no effort limit > 0"),
    ]:
        with pytest.raises(ConfigError, match=match):
            compose_config(["robot=stickybot_legs", override])
    with pytest.raises(ConfigError, match=r"experiment=actuation needs a robot with legs"):
        compose_config(["experiment=actuation", "robot=stickybot"])


# ----------------------------------------------------------------------------
# The experiments end to end (full tier).


@pytest.mark.full
def test_actuation_experiments_write_documented_files(tmp_path):
    """actuation, posture and motor_sizing (small): every case of actuation.json re-checked from the file
    alone: its torque rows are +-R^T J_k over tau_max, its joint torques J^T F of its forces, and its
    margin HiGHS' (rows rebuilt from the file's Jacobians) to 1e-7 N."""

    from gecko_sweeps.run import run_experiment

    small = ["solver.progress=false", f"out_dir={tmp_path}"]
    s = run_experiment(
        compose_config(
            [
                "experiment=actuation",
                "experiment.actuation.inclines.step=30",
                "experiment.actuation.case_every_deg=60",
                *small,
            ]
        ),
        str(tmp_path / "a"),
    )
    assert s["flagged_points"] == 0 and s["highs_checked"] >= 8 and s["max_highs_diff_N"] <= EXACT_TOL
    s = run_experiment(
        compose_config(["experiment=posture", "experiment.actuation.heights.step=0.006", *small]), str(tmp_path / "p")
    )
    assert s["flagged_points"] == 0 and s["max_highs_diff_N"] <= EXACT_TOL
    s = run_experiment(
        compose_config(
            [
                "experiment=motor_sizing",
                "experiment.actuation.steps=40",
                "experiment.actuation.sizing_inclines_deg=[0,90,150]",
                *small,
            ]
        ),
        str(tmp_path / "m"),
    )
    assert (
        s["min_highs_margin_certified_N"] >= 0.5 - EXACT_TOL
        and s["budget_highs_kg"] <= s["budget_gradient_descent_kg"] + 1e-12
    )
    data = json.loads((tmp_path / "actuation.json").read_text())
    assert {c["experiment"] for c in data["cases"]} == {"actuation", "posture", "motor_sizing"}
    assert all(c["name"].startswith(c["experiment"] + "_") for c in data["cases"])
    assert set(data["summaries"]) == {"actuation", "posture", "motor_sizing"}
    for case in data["cases"][::2]:
        one = sc.scene_from_dict(case["scene"])
        Js, taus = [], []
        for c in case["scene"]["contacts"]:
            if "jacobian" not in c:
                continue
            J, tm, R = np.asarray(c["jacobian"]), np.asarray(c["tau_max"]), np.asarray(c["rotation"])
            n = J.shape[1]
            A, p = np.asarray(c["rows"])[-2 * n :], np.asarray(c["p"])[-2 * n :]
            np.testing.assert_allclose(A[0::2], -(R.T @ J).T, atol=1e-12)
            np.testing.assert_allclose(A[1::2], (R.T @ J).T, atol=1e-12)
            np.testing.assert_allclose(p, -np.repeat(tm, 2), atol=1e-12)
            F = R @ np.asarray(c["force"])
            np.testing.assert_allclose(c["joint_torques"], J.T @ F, atol=1e-12)
            # Each torque row's distance (tau_max - |tau|) / |J_k| is at least the margin (negative where it fails).
            assert np.all(np.abs(c["joint_torques"]) <= tm - case["margin"] * np.linalg.norm(J, axis=0) + 1e-9)
            Js.append(J)
            taus.append(tm)
        ref = reference.lp_actuated_scene(one, Js, taus).margin
        assert abs(ref - case["margin"]) <= EXACT_TOL
    for name in ("actuation", "posture", "motor_sizing"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000


@pytest.mark.full
def test_torque_rows_on_a_terrain_scene_against_highs(sticky):
    """Any scene takes torque rows (legs.actuate): StickyBot-like legs in a 150 deg inside corner
    (terrain.corner_scene), the posture found by legs.posture_for (feet where the corner puts them,
    to 1e-10 m), limits small enough to bind (0.05 N m). Reference: HiGHS with the rows from the
    Jacobians, exact within 1e-7 N; the margin below the corner's without torque rows."""
    from gecko_jax.model import terrain

    q0 = legs.zero_posture(sticky)
    plain = jax.tree_util.tree_map(np.asarray, legs.robot_at(sticky, q0))
    corner = terrain.corner_scene(plain, PADS, 150.0)
    with pytest.raises(ValueError, match=r"scene\.contacts\[0\] \('foot1'\) lies .* from where the leg puts"):
        legs.actuate(corner, sticky, q0)
    q = legs.posture_for(sticky, np.stack([np.asarray(c.position) for c in corner.contacts[:4]]))
    weak = legs.with_tau_max(sticky, [np.full(3, 0.05)] * 4)
    sol = gj.solve_scene(legs.actuate(corner, weak, q), settings=EXACT)
    Js = legs.jacobians(weak, q)
    rows = {i: reference.torque_body_rows(np.asarray(J), np.full(3, 0.05)) for i, J in enumerate(Js)}
    ref = reference.lp_scene(corner, body_rows=rows).margin
    assert abs(float(sol.margin) - ref) <= EXACT_TOL
    assert ref < reference.lp_scene(corner).margin - 0.01


def test_urdf_inertia_against_the_parallel_axis_theorem_by_hand(tmp_path):
    """Two links, one fixed to the other 0.3 m along x and turned 90 deg about z: the total inertia
    about the common COM written out by hand (the rotated tensor, then m (|d|^2 I - d d^T)), 1e-12."""
    from gecko_jax.model.urdf import urdf_inertia

    urdf = tmp_path / "two.urdf"
    urdf.write_text(
        """<robot name="two">
  <link name="a"><inertial><mass value="1.0"/><origin xyz="0 0 0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial></link>
  <link name="b"><inertial><mass value="2.0"/><origin xyz="0 0 0"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.003"/></inertial></link>
  <joint name="ab" type="fixed"><parent link="a"/><child link="b"/>
    <origin xyz="0.3 0 0" rpy="0 0 1.5707963267948966"/></joint>
</robot>"""
    )
    m, c, inertia = urdf_inertia(str(urdf))
    assert m == 3.0 and np.allclose(c, [0.2, 0.0, 0.0], atol=1e-15)
    # b's tensor turned 90 deg about z swaps its x and y; d_a = -0.2 x, d_b = 0.1 x.
    want = np.diag([0.01, 0.02, 0.03]) + np.diag([0.002, 0.001, 0.003])
    want += 1.0 * np.diag([0.0, 0.04, 0.04]) + 2.0 * np.diag([0.0, 0.01, 0.01])
    assert np.allclose(inertia, want, atol=1e-12)
