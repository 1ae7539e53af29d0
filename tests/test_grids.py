"""General grids (gecko_jax.workflows.sweeps.grid), angle maps, robots as configs, and the new experiment kinds.

References: direct ``gj.margin`` / ``solve_margin`` calls (the grid's batching
must not change a number: 1e-9 N), scipy's HiGHS (``lp_margin``; the smoothed
margin lies in ``[d* - gap_bound, d*]``), and the flat-ground support polygon.
"""

import csv
import os

import numpy as np
import pytest
from helpers import TABLE_I_25, compose_config

import gecko_jax as gj
from gecko_jax.model.robot import AngleMap, inside_polygon, shift_com, support_polygon
from gecko_jax.workflows import sweeps
from gecko_sweeps.common import grid_coords
from gecko_sweeps.run import run_experiment

SMALL = ["solver.progress=false", "experiment.check_points=4"]
QUIET = sweeps.RunOptions(progress=False)
# Rounding slack on top of the gap bound when comparing with HiGHS (its own tolerance is 1e-9).
SLACK = 1e-6


def _robot(name):
    return compose_config([f"robot={name}"]).robot


def test_stickybot_map_is_bitwise_stickybot_angles():
    f, r = np.meshgrid(np.linspace(-180, 180, 37), np.linspace(-180, 180, 19), indexing="ij")
    a = AngleMap.stickybot().angles(dict(front=f, rear=r))
    b = np.asarray(gj.stickybot_angles(f, r))
    assert np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b))
    free = AngleMap.free(3)
    assert free.names == ("phi_1", "phi_2", "phi_3")
    np.testing.assert_array_equal(free.angles(dict(phi_2=5.0)), [0.0, 5.0, 0.0])


@pytest.mark.parametrize(
    "dofs, match",
    [
        ({"a": [(0, 1)], "b": [(0, -1)]}, "foot 0 is driven by two DOFs"),
        ({"a": [(4, 1)]}, "names foot 4"),
        ({"a": [(0, 2)]}, r"signs\[0\] must be \+1 or -1"),
        ({"mu": [(0, 1)]}, "reserved"),
    ],
)
def test_bad_angle_maps_are_refused(dofs, match):
    with pytest.raises(ValueError, match=match):
        AngleMap.from_dofs(3, dofs)


@pytest.mark.full
def test_grid_equals_direct_margin_calls():
    rb = gj.stickybot()
    am = AngleMap.stickybot()
    axes = {"rear": [0.0, 75.0, 180.0], "incline_deg": [0.0, 90.0, 150.0], "tail": [1, 0], "front": [10.0, 40.0]}
    res = sweeps.grid(sweeps.GridSpec(rb, TABLE_I_25, axes, angle_map=am), QUIET)
    assert res["margin"].dims == tuple(axes) and res["margin"].shape == (3, 3, 2, 2)
    rng = np.random.default_rng(3)
    for _ in range(8):
        i = tuple(rng.integers(0, n) for n in res["margin"].shape)
        v = {k: c[j] for (k, c), j in zip(grid_coords(res).items(), i, strict=False)}
        r2 = rb if v["tail"] else rb.replace(tail_position=None)
        d = float(gj.margin(r2, TABLE_I_25, v["incline_deg"], am.angles(dict(rear=v["rear"], front=v["front"]))))
        assert res["margin"].values[i] == pytest.approx(d, abs=1e-9)


@pytest.mark.full
def test_warm_started_grid_equals_the_cold_one():
    # Schedule.warm_start: each call holds whole runs of the last axis (rear), solved along
    # it; structure axes (tail) run apart. Reference: the cold grid and direct margin calls.
    rb, am = gj.stickybot(), AngleMap.stickybot()
    axes = {"tail": [1, 0], "front": np.arange(0.0, 91.0, 30.0), "rear": np.arange(0.0, 181.0, 10.0)}
    spec = sweeps.GridSpec(rb, TABLE_I_25, axes, angle_map=am, incline_deg=90.0, fields=["iterations"])
    cold = sweeps.grid(spec, QUIET)
    warm = sweeps.grid(spec, sweeps.RunOptions(schedule=gj.Schedule(warm_start=True), progress=False))
    assert bool(warm["converged"].all()) and bool(cold["converged"].all())
    # The same barrier point (rounding: measured 5e-15 N on Fig. 8's map).
    np.testing.assert_allclose(warm["margin"].values, cold["margin"].values, rtol=0, atol=1e-9)
    it_w, it_c = warm["iterations"].values, cold["iterations"].values
    np.testing.assert_array_equal(it_w[..., 0], it_c[..., 0])  # each run's first point starts cold
    assert it_w[..., 1:].mean() <= 0.8 * it_c[..., 1:].mean()
    d = float(gj.margin(rb, TABLE_I_25, 90.0, am.angles(dict(front=60.0, rear=170.0))))
    assert float(warm["margin"].sel(tail=1, front=60.0, rear=170.0)) == pytest.approx(d, abs=1e-9)


@pytest.mark.full
def test_geometry_axes_equal_per_robot_loops():
    # Three-contact robot: COM offsets, mass, friction and actuation mode vary the robot per point (vmap).
    cfg = _robot("tripod")
    rb, am = cfg.robot(), cfg.angle_map()
    axes = {
        "com_dx": [-0.03, 0.04],
        "incline_deg": [45.0, 120.0],
        "com_dy": [0.0, 0.05],
        "mass": [0.2, 0.5],
        "mu": [0.6, 1.0],
        "lateral_internal": [1, 0],
    }
    res = sweeps.grid(sweeps.GridSpec(rb, TABLE_I_25, axes, angle_map=am, fields=["forces_body"]), QUIET)
    for i in np.ndindex(*res["margin"].shape):
        v = {k: c[j] for (k, c), j in zip(grid_coords(res).items(), i, strict=False)}
        moved = shift_com(rb, v["com_dx"], v["com_dy"])
        r2 = gj.Robot(np.asarray(moved.foot_positions), v["mass"], None)
        sol = gj.solve_margin(
            r2,
            TABLE_I_25.replace(mu=v["mu"]),
            v["incline_deg"],
            am.angles(),
            lateral_internal=bool(v["lateral_internal"]),
        )
        assert res["margin"].values[i] == pytest.approx(float(sol.margin), abs=1e-9, nan_ok=True)
        np.testing.assert_allclose(res["forces_body"].values[i], sol.forces_body, atol=1e-8)


@pytest.mark.parametrize("name", [pytest.param("hexapod", marks=pytest.mark.full), "tripod"])
def test_flat_ground_law_and_highs(name):
    # Level ground: every COM inside the support polygon can be held by
    # compression alone, so the exact margin is >= 0 there and the smoothed one >= -gap_bound.
    cfg = _robot(name)
    rb, am = cfg.robot(), cfg.angle_map()
    dx, dy = np.linspace(-0.2, 0.2, 9), np.linspace(-0.25, 0.25, 11)
    spec = sweeps.GridSpec(rb, TABLE_I_25, {"com_dx": dx, "com_dy": dy}, angle_map=am, incline_deg=0.0)
    res = sweeps.grid(spec, QUIET)
    margin, gap = res["margin"].values, res.attrs["gap_bound"]
    _, eqs = support_polygon(rb)
    X, Y = np.meshgrid(dx, dy, indexing="ij")
    inside = inside_polygon(np.stack([X, Y], -1), eqs)
    assert inside.sum() >= 10 and (~inside).sum() >= 10
    assert np.all(margin[inside] >= -gap)
    rng = np.random.default_rng(0)
    for i, j in zip(rng.integers(0, 9, 4), rng.integers(0, 11, 4), strict=False):
        moved = shift_com(rb, dx[i], dy[j])
        r2 = gj.Robot(
            np.asarray(moved.foot_positions),
            float(rb.mass),
            None if rb.tail_position is None else np.asarray(moved.tail_position),
        )
        exact = gj.lp_margin(r2, TABLE_I_25, 0.0, am.angles())
        assert -SLACK <= exact - margin[i, j] <= gap + SLACK


def test_bad_axes_fail_before_any_solve():
    rb = gj.stickybot()
    with pytest.raises(ValueError, match=r"axes\.knee is not a grid axis"):
        sweeps.GridSpec(rb, TABLE_I_25, {"knee": [1.0]}, angle_map=AngleMap.stickybot())
    with pytest.raises(ValueError, match=r"axes\.incline_deg must lie in \[-180, 180\]"):
        sweeps.GridSpec(rb, TABLE_I_25, {"incline_deg": [0.0, 200.0]})
    with pytest.raises(ValueError, match=r"axes\.alpha_deg .*\(0, 90\)"):
        sweeps.GridSpec(rb, TABLE_I_25, {"alpha_deg": [10.0, 90.0]})
    with pytest.raises(ValueError, match=r"axes\.com_dx must be finite"):
        sweeps.GridSpec(rb, TABLE_I_25, {"com_dx": [0.0, np.nan]})
    with pytest.raises(ValueError, match=r"angle map covers 4 feet but the robot has 3"):
        sweeps.GridSpec(_robot("tripod").robot(), TABLE_I_25, {"rear": [0.0]}, angle_map=AngleMap.stickybot())


def test_issue_overrides_now_run():
    # The issue's two failures: six feet on a StickyBot experiment, and an integer for a float.
    six = "[[0.1,0.1,-0.02],[0,0.1,-0.02],[-0.1,0.1,-0.02],[-0.1,-0.1,-0.02],[0,-0.1,-0.02],[0.1,-0.1,-0.02]]"
    cfg = compose_config(["experiment=fig10", f"robot.foot_positions={six}", "robot.mass=1"])
    assert len(cfg.robot.foot_positions) == 6 and cfg.robot.foot_positions[1][0] == 0.0
    assert cfg.angle_map().n_feet == 6


def _lp_point(cfg, inc, ang, dx=0.0, dy=0.0, tail=True):
    rb = cfg.robot.robot()
    moved = shift_com(rb, dx, dy)
    r2 = gj.Robot(
        np.asarray(moved.foot_positions),
        float(rb.mass),
        np.asarray(moved.tail_position) if (tail and rb.tail_position is not None) else None,
    )
    return gj.lp_margin(r2, cfg.adhesion.limit(), inc, ang, lateral_internal=cfg.experiment.lateral_internal)


EXPERIMENT_RUNS = {
    "fig8": ["experiment.axes.front.step=45", "experiment.axes.rear.step=60"],
    "fig10": ["experiment.axes.incline_deg.step=45"],
    "grid": ["experiment.axes.incline_deg.step=60", "experiment.axes.mu.values=[0.5,1.0]"],
    "active_tail": ["experiment.axes.incline_deg.step=45"],
    "head_down": ["experiment.axes.incline_deg.step=60", "experiment.best_step_deg=60"],
    "support_region": [
        "experiment.support_region.inclines_deg=[0,135]",
        "experiment.support_region.best_step_deg=90",
        "experiment.support_region.step_m=0.1",
        "experiment.support_region.margin_m=0.1",
    ],
    "passive_ankle": [
        "experiment.axes.incline_deg.step=90",
        "experiment.passive_ankle.starts=3",
        "experiment.passive_ankle.max_iter=8",
        "experiment.best_step_deg=30",
    ],
    "fig11": [
        "experiment.gait.samples_per_phase=2",
        "experiment.gait.tradeoff_points=2",
        "experiment.gait.reference_checks=0",
        "experiment.gait.speed_hz.start=1.0",
        "experiment.gait.speed_hz.stop=3.0",
        "experiment.gait.speed_hz.step=2.0",
    ],
    "design_overhang": [
        "experiment.design.steps=2",
        "experiment.design.starts=1",
        "experiment.design.angle_starts=1",
        "experiment.design.log_every=2",
        "experiment.design.inclines_deg=[135]",
    ],
}


@pytest.mark.full
@pytest.mark.parametrize("robot", ["hexapod", "tripod"])
@pytest.mark.parametrize("experiment", sorted(EXPERIMENT_RUNS))
def test_experiments_run_for_other_robots(tmp_path, robot, experiment):
    extra = list(EXPERIMENT_RUNS[experiment])
    if experiment == "design_overhang" and robot == "tripod":
        extra.append("experiment.design.mirror_symmetric=false")  # three feet have no mirror pairs
    if experiment == "active_tail" and robot == "tripod":
        cfg = compose_config([f"experiment={experiment}", f"robot={robot}", *SMALL, *extra])
        with pytest.raises(ValueError, match="needs a robot with a tail"):
            run_experiment(cfg, str(tmp_path))
        return
    if experiment == "fig11" and robot == "tripod":  # three feet cannot trot in two diagonal pairs
        with pytest.raises(Exception, match=r"experiment\.gait\.pairs must name distinct feet in 0\.\.2"):
            compose_config([f"experiment={experiment}", f"robot={robot}", *SMALL, *extra])
        return
    cfg = compose_config([f"experiment={experiment}", f"robot={robot}", *SMALL, *extra])
    s = run_experiment(cfg, str(tmp_path))
    assert s["figure"] == experiment
    pngs = [p for p in os.listdir(tmp_path) if p.endswith(".png")]
    assert pngs and all((tmp_path / p).stat().st_size > 10_000 for p in pngs)
    if "max_exact_minus_smoothed_N" in s:  # HiGHS at the argmax and random points, inside the run
        assert -SLACK <= s["min_exact_minus_smoothed_N"] and s["max_exact_minus_smoothed_N"] <= s["gap_bound_N"] + SLACK
    if experiment == "fig8":
        assert s["max_abs_smoothed_minus_exact_N"] <= s["gap_bound_N"]
    am = cfg.angle_map()
    gap = s.get("gap_bound_N", 0.0)
    # The data files themselves against HiGHS at a few points.
    if experiment == "support_region":
        z = np.load(tmp_path / "support_region.npz")
        assert z["margin"].shape == (2, len(z["com_dx"]), len(z["com_dy"]))
        assert z["foot_angles_deg"].shape == (2, len(cfg.robot.foot_positions))
        for k, i, j in ((0, 1, 2), (1, 2, 3), (1, 0, 0)):
            exact = _lp_point(cfg, z["incline_deg"][k], z["foot_angles_deg"][k], z["com_dx"][i], z["com_dy"][j])
            assert -SLACK <= exact - z["margin"][k, i, j] <= gap + SLACK
        assert s["flat_ground_law_holds"]
    if experiment == "head_down":
        rows = list(csv.reader(open(tmp_path / "head_down.csv")))
        assert rows[0] == ["incline_deg", "aligned", "reversed", "best", "best_rear_deg"]
        data = np.array(rows[1:], float)
        assert np.all(data[:, 3] >= np.maximum(data[:, 1], data[:, 2]) - 1e-6)
        for row in data[[0, 3]]:
            for col, rear in ((1, 0.0), (2, 180.0), (3, row[4])):
                exact = _lp_point(cfg, row[0], am.angles({cfg.experiment.rear_dof: rear}))
                assert -SLACK - 1e-6 <= exact - row[col] <= gap + SLACK + 1e-6  # CSV rounding: 1e-6 N
    if experiment == "fig11":  # the hexapod's middle feet stay in stance through the trot
        assert s["max_abs_margin_minus_highs_N"] <= s["gap_bound_N"] and s["foot_force_at_D_N"] <= 1e-6
    if experiment == "passive_ankle":
        import json

        from gecko_jax.workflows.ankles import aligned_angles, wrap_deg

        doc = json.load(open(tmp_path / "passive_ankle.json"))
        feet = doc["ankle_feet"]
        fixed = np.asarray(doc["fixed_point"])
        assert fixed.any()
        # Each reported fixed point is one, checked by a direct solve (not the iteration's batch):
        # the max-margin forces at those angles point the casters' T axes where they already are.
        for i, j in zip(*np.nonzero(fixed), strict=False):
            ang = am.angles()
            ang[feet] = doc["angles_deg"][i][j]
            sol = gj.solve_margin(
                cfg.robot.robot(),
                cfg.adhesion.limit(),
                doc["incline_deg"][i],
                ang,
                lateral_internal=cfg.experiment.lateral_internal,
            )
            turn = wrap_deg(aligned_angles(np.asarray(sol.forces_body), feet) - np.asarray(doc["angles_deg"][i][j]))
            assert np.max(np.abs(turn)) <= 1e-5  # 10x the Newton stop (tol_deg = 1e-6); batching moves it ~1e-13
            assert float(sol.margin) == pytest.approx(doc["margin"][i][j], abs=1e-9)


def _wall_scene():
    from gecko_jax.model import scene as sc

    # StickyBot on level ground with its rear feet reversed: a scene whose body the grid then turns.
    return sc.from_robot(gj.stickybot(), TABLE_I_25, 0.0, np.asarray(gj.stickybot_angles(0.0, 180.0)))


def test_scene_grid_roll_is_the_incline_and_mass_the_robots():
    # Reference: the robot path (gj.margin at the same inclines and masses): roll about the body's X
    # is the incline (docs/model.md), so the two agree to rounding (1e-12 N).
    inc, masses = np.arange(-150.0, 181.0, 30.0), [0.3, 0.7]
    spec = sweeps.SceneGridSpec(_wall_scene(), {"roll_deg": inc, "mass": masses}, fields=("forces_body",))
    res = sweeps.grid(spec, QUIET)
    assert res["margin"].dims == ("roll_deg", "mass") and res["forces_body"].dims[-2:] == ("contact", "component")
    for j, m in enumerate(masses):
        sol = gj.solve_margin(gj.stickybot(mass=m), TABLE_I_25, inc, gj.stickybot_angles(0.0, 180.0))
        np.testing.assert_allclose(res["margin"].values[:, j], sol.margin, rtol=0, atol=1e-12)
        np.testing.assert_allclose(res["forces_body"].values[:, j, :4], sol.forces_body, rtol=0, atol=1e-8)
        np.testing.assert_allclose(res["forces_body"].values[:, j, 4, 2], sol.tail_force, rtol=0, atol=1e-8)


def test_scene_grid_starts_every_point_cold_and_records_its_schedule():
    """A scene grid's chunks are flat (no grid axis to continue along): a warm schedule must not
    chain its points (bit for bit the cold grid: margins and iterations), and the grid records the
    schedule it ran with beside its settings. Reference: the same grid with the default schedule."""
    import json

    spec = sweeps.SceneGridSpec(_wall_scene(), {"roll_deg": np.arange(0.0, 181.0, 5.0)}, fields=("iterations",))
    cold = sweeps.grid(spec, QUIET)
    warm = sweeps.grid(spec, sweeps.RunOptions(schedule=gj.Schedule(warm_start=True), progress=False))
    np.testing.assert_array_equal(warm["margin"].values, cold["margin"].values)
    np.testing.assert_array_equal(warm["iterations"].values, cold["iterations"].values)
    assert json.loads(warm.attrs["solver_schedule"]) == {"loop_points": None, "warm_start": True, "refill": False}
    assert json.loads(cold.attrs["solver_schedule"])["warm_start"] is False


def test_scene_grid_turns_gravity_and_agrees_with_highs():
    # References: scipy's Rotation for R = Ry(pitch) Rx(roll) (the body sees R^T g), and HiGHS
    # (lp_scene) at every point: 0 <= d* - smoothed <= gap_bound, plus HiGHS's 1e-9 and rounding (SLACK).
    from scipy.spatial.transform import Rotation

    from gecko_jax.model import scene as sc

    base = _wall_scene()
    roll, pitch = [20.0, 95.0, -160.0], [-50.0, 0.0, 35.0]
    res = sweeps.grid(sweeps.SceneGridSpec(base, {"pitch_deg": pitch, "roll_deg": roll}), QUIET)
    gap = res.attrs["gap_bound"]
    for i, p in enumerate(pitch):
        for j, r in enumerate(roll):
            R = Rotation.from_euler("xy", [r, p], degrees=True)  # extrinsic x then y: Ry Rx
            g = R.inv().apply([0.0, 0.0, -1.0])
            np.testing.assert_allclose(np.asarray(sc.gravity_from_rpy(np.radians(r), np.radians(p))), g, atol=1e-15)
            exact = gj.lp_scene(base.replace(gravity=g)).margin
            m = float(res["margin"].values[i, j])
            assert -SLACK <= exact - m <= gap + SLACK, (p, r, exact, m)


def test_scene_grid_checks_before_any_solve(tmp_path):
    from gecko_jax.model import scene as sc
    from gecko_jax.workflows import store

    base = _wall_scene()
    with pytest.raises(ValueError, match=r"axes\.incline_deg is not a scene grid axis; accepted: roll_deg"):
        sweeps.SceneGridSpec(base, {"incline_deg": [0.0]})
    with pytest.raises(ValueError, match=r"axes\.pitch_deg must lie in \[-180, 180\]"):
        sweeps.SceneGridSpec(base, {"pitch_deg": [0.0, 190.0]})
    with pytest.raises(ValueError, match=r"axes\.mass must be > 0 kg"):
        sweeps.SceneGridSpec(base, {"mass": [-1.0]})
    with pytest.raises(ValueError, match=r"fields \['tail_force'\] are not per-point fields of a scene"):
        sweeps.SceneGridSpec(base, {"mass": [1.0]}, fields=("tail_force",))
    batched = sc.from_robot(gj.stickybot(), TABLE_I_25, np.array([0.0, 90.0]), np.zeros(4))
    with pytest.raises(ValueError, match=r"scene must be one problem \(no batch\)"):
        sweeps.SceneGridSpec(batched, {"mass": [1.0]})
    with pytest.raises(ValueError, match=r"scene\.mass must be > 0 kg"):
        sweeps.SceneGridSpec(base.replace(mass=0.0), {"roll_deg": [0.0]})
    # The store holds what the in-memory grid returns, for scenes too.
    spec = sweeps.SceneGridSpec(base, {"roll_deg": [0.0, 60.0, 120.0], "mass": [0.4, 0.8]})
    st = store.grid_to_store(str(tmp_path / "s.zarr"), spec, QUIET, block_points=2)
    assert st.complete and st.blocks_total == 3
    ds, mem = store.open_dataset(st.path), sweeps.grid(spec, QUIET)
    np.testing.assert_allclose(ds["margin"].values, mem["margin"].values, rtol=0, atol=1e-14)
    assert ds.attrs["scene"] == mem.attrs["scene"] and "robot" not in ds.attrs
