"""Sweeps: configs compose and validate, outputs have documented names/shapes, paper claims, sharding."""

import csv
import dataclasses
import glob
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import CONFIGS, TABLE_I_25, compose_config

import gecko_jax as gj
from gecko_jax.workflows import sweeps
from gecko_sweeps.grid_run import FIG10_COLUMNS
from gecko_sweeps.run import run_experiment

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXPERIMENTS = sorted(os.path.basename(p)[:-5] for p in glob.glob(os.path.join(CONFIGS, "experiment", "*.yaml")))
SMALL = ["solver.progress=false", "experiment.check_points=8"]


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_every_experiment_composes_and_validates(name):
    cfg = compose_config([f"experiment={name}"])
    assert cfg.experiment.name == name


@pytest.mark.parametrize(
    "group, option",
    [
        ("adhesion", "table1_a15"),
        ("robot", "stickybot_no_tail"),
        ("robot", "hexapod"),
        ("robot", "tripod"),
        ("robot", "stickybot_legs"),
        ("robot", "hexapod_legs"),
        ("solver", "fast"),
        ("solver", "float32"),
        ("solver", "exact"),
    ],
)
def test_every_group_option_composes(group, option):
    cfg = compose_config([f"{group}={option}"])
    assert cfg is not None


@pytest.mark.parametrize(
    "overrides, dtype",
    [([], "float64"), (["solver=float32"], "float32"), (["solver.precision=mixed"], "float32")],
)
def test_solver_config_defaults_to_the_dtypes_settings(overrides, dtype):
    # max_iter and t_final null: BarrierSettings.for_dtype of the first pass (40 / 2e4 in
    # float64, 80 / 5e3 in float32); a set value wins.
    want = gj.BarrierSettings.for_dtype(dtype)
    got = compose_config(overrides).solver.settings()
    assert (got.max_iter, got.t_final) == (want.max_iter, want.t_final)
    assert compose_config([*overrides, "solver.max_iter=12"]).solver.settings().max_iter == 12
    # The booleans reach the schedule as given (defaults off), loop_chunk its loops.
    sched = compose_config(overrides).solver.schedule()
    assert sched == gj.Schedule(loop_points=None, warm_start=False, refill=False)
    assert compose_config([*overrides, "solver.refill=true"]).solver.schedule().refill is True
    assert compose_config([*overrides, "solver.loop_chunk=64"]).solver.schedule().loop_points == 64


def test_a_bad_loop_chunk_names_the_config_key():
    # The library says Schedule.loop_points; the config's key is solver.loop_chunk.
    from gecko_sweeps.schema import ConfigError, SolverConfig

    with pytest.raises(ConfigError, match=r"^solver\.loop_chunk must be an integer >= 1 or None; got 0$"):
        SolverConfig(loop_chunk=0)
    with pytest.raises(ConfigError, match=r"^solver\.warm_start needs smoothed mode"):
        SolverConfig(t_final=float("inf"), warm_start=True)


@pytest.mark.parametrize(
    "override, match",
    [
        ("robot.mass=-1", r"robot\.mass must be > 0"),
        ("robot.foot_positions=[[0,0.1],[1,1,1],[2,2,2]]", r"robot\.foot_positions\[0\] must be 3 numbers"),
        ("adhesion.alpha_deg=95", r"adhesion\.alpha_deg .*\(0, 90\)"),
        (
            "robot.foot_positions=[[0.0,0.1,-0.02],[0.0,0.0,-0.02],[0.0,-0.1,-0.02]]",
            r"robot\.foot_positions .*singular",
        ),
        ("adhesion.mu=0", r"adhesion\.mu must be > 0"),
        ("experiment.axes.front.stop=-5", r"experiment\.axes\.front: empty axis"),
        ("experiment.axes.rear.step=0", r"experiment\.axes\.rear: step must be > 0"),
        ("+experiment.axes.knee={values:[1]}", r"experiment\.axes\.knee is not a grid axis"),
        ("+experiment.axes.mu={values:[0.5,-1]}", r"experiment\.axes\.mu must be > 0"),
        ("+experiment.axes.tail=[0.5]", r"experiment\.axes\.tail takes 0 or 1"),
        ("+experiment.axes.mass={values:[1],stop:2}", r"experiment\.axes\.mass: give either values or start/stop/step"),
        ("+experiment.axes.mass={top:2}", r"experiment\.axes\.mass has unknown keys \['top'\]"),
        ("robot=tripod +experiment.axes.tail={values:[1]}", r"experiment\.axes\.tail = 1 .* needs a robot with a tail"),
        ("experiment=fig10 experiment.rear_dof=hind", r"experiment\.rear_dof: 'hind' is not an angle DOF"),
        ("robot.angle_dofs.front.feet=[1,7]", r"robot\.angle_dofs\.front\.feet: foot 7 does not exist"),
        ("robot.angle_dofs.rear.signs=[1,2]", r"robot\.angle_dofs\.rear\.signs must be \+1 or -1"),
        ("robot.angle_dofs.rear.feet=[1,3]", r"robot\.angle_dofs: foot 1 is driven by two DOFs"),
        ("+experiment.angles_deg.knee=3", r"experiment\.angles_deg\.knee is not an angle DOF"),
        ("solver.dtype=float16", r"solver\.dtype must be"),
        ("robot.mass=heavy", r"robot\.mass"),
        ("solver.max_iter=0", r"solver\.max_iter must be an integer >= 1"),
        ("solver.t_final=-5", r"solver\.t_final must be > 0"),
        ("solver=exact solver.dtype=float32", r"exact LP mode.*float64"),
        ("solver.method=dual", r"solver\.method must be one of"),
        ("solver=simplex solver.t_final=2e4", r"solver\.method 'simplex' solves the exact LP"),
        ("solver.precision=half", r"solver\.precision must be null or 'mixed'"),
        ("solver.precision=mixed solver.dtype=float32", r"solver\.precision='mixed' .* must be 'float64'"),
        ("experiment=fig11 experiment.gait.duty_factor=0.4", r"experiment\.gait\.duty_factor must lie in \(0\.5, 1\)"),
        ("experiment=fig11 experiment.gait.floor=-1", r"experiment\.gait\.floor must be >= 0"),
        ("experiment=fig11 experiment.gait.pairs=[[0,1],[1,3]]", r"experiment\.gait\.pairs must name distinct"),
        ("experiment=risk experiment.risk.spreads=[0.1,-0.2]", r"experiment\.risk\.spreads must list .* \[0, 1\)"),
        ("experiment=risk experiment.risk.eps=[0.5]", r"experiment\.risk\.eps must list probabilities in \(0, 0\.5\)"),
        ("experiment=risk experiment.risk.samples=99", r"experiment\.risk\.samples must be >= 100"),
        ("experiment=contingency experiment.contingency.k=[0]", r"experiment\.contingency\.k must list .* \[1, 3\]"),
    ],
)
def test_bad_override_names_the_key(override, match):
    extra = ["robot.tail_position=null"] if override.startswith("robot.foot_positions") else []
    with pytest.raises(Exception, match=match):
        compose_config(["experiment=fig8", *override.split(), *extra])


@pytest.mark.full
def test_fig8_outputs_and_paper_value(tmp_path):
    cfg = compose_config(["experiment=fig8", "experiment.axes.front.step=10", "experiment.axes.rear.step=10", *SMALL])
    s = run_experiment(cfg, str(tmp_path))
    z = np.load(tmp_path / "fig8.npz")
    assert z["front_deg"].shape == (10,) and z["rear_deg"].shape == (19,)
    assert z["margin"].shape == (10, 19)
    assert (tmp_path / "fig8.png").stat().st_size > 10_000
    # Paper: plateau ~0.51 N. Exact max on this grid (it holds front 0 / rear 90): 0.511 N.
    assert round(s["ours_exact_at_argmax_N"], 3) == 0.511
    assert 0 <= s["ours_exact_at_argmax_N"] - s["ours_smoothed_max_N"] <= s["gap_bound_N"]
    assert s["max_abs_smoothed_minus_exact_N"] <= s["gap_bound_N"]  # over every grid point
    assert s["max_abs_exact_minus_highs_N"] <= 1e-6  # exact mode vs HiGHS at the checked points
    assert s["flagged_points"] == 0
    assert json.load(open(tmp_path / "summary.json"))["figure"] == "fig8"


@pytest.mark.full
def test_fig9_paper_value(tmp_path):
    cfg = compose_config(["experiment=fig9", "experiment.axes.front.step=20", "experiment.axes.rear.step=20", *SMALL])
    s = run_experiment(cfg, str(tmp_path))
    # Paper: ~0.1 N along the opposition band. Exact max on a 20-degree grid: 0.097 N.
    assert round(s["ours_exact_at_argmax_N"], 3) == 0.097
    assert np.load(tmp_path / "fig9.npz")["margin"].shape == (19, 19)


def test_fig10_outputs_and_claims(tmp_path):
    cfg = compose_config(["experiment=fig10", "experiment.axes.incline_deg.step=5", *SMALL])
    s = run_experiment(cfg, str(tmp_path))
    with open(tmp_path / "fig10.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == FIG10_COLUMNS and len(rows) == 1 + 37
    data = np.array(rows[1:], float)

    def at(deg, col):
        return data[np.argmin(np.abs(data[:, 0] - deg)), FIG10_COLUMNS.index(col)]

    assert at(0, "reversed") > at(0, "aligned")  # level ground: reversed wins
    assert at(90, "aligned") > at(90, "reversed")  # wall: aligned wins
    assert at(135, "aligned") < 0  # overhang: aligned fails
    assert at(110, "reversed") > 0  # 20 deg overhang: reversed clings
    assert all(s["claims"].values())
    assert s["max_abs_smoothed_minus_exact_N"] <= 17 / 2e4


FIG11_KEYS = {
    "strategy",
    "t",
    "label",
    "incline_deg",
    "mass",
    "com_accel",
    "attached",
    "foot_positions",
    "tail_position",
    "foot_angles_deg",
    "lateral_internal",
    "mu",
    "alpha_deg",
    "f_max",
    "forces_foot",
    "tail_force",
    "margin",
    "max_margin",
    "effort",
    "floor",
}


# On the worker that runs tests/test_gait.py: the stride's solves compile once.
@pytest.mark.full
@pytest.mark.xdist_group("gait_trot")
def test_fig11_outputs_and_checks(tmp_path):
    # A coarse stride and a speed grid that brackets the zero crossing (no bisection).
    cfg = compose_config(
        [
            "experiment=fig11",
            "experiment.gait.samples_per_phase=3",
            "experiment.gait.tradeoff_points=4",
            "experiment.gait.reference_checks=1",
            "experiment.gait.speed_hz.start=1.0",
            "experiment.gait.speed_hz.stop=3.0",
            "experiment.gait.speed_hz.step=1.0",
        ]
    )
    s = run_experiment(cfg, str(tmp_path))
    doc = json.load(open(tmp_path / "fig11.json"))
    assert set(doc) >= {"samples", "robot", "settings"}
    recs = doc["samples"]
    assert {r["strategy"] for r in recs} == {"max_margin", "least_effort"}
    assert all(FIG11_KEYS <= set(r) for r in recs)
    A, p = (np.asarray(v) for v in gj.DirectionalAdhesion(1.0, 15.0, 3.0).rows())
    for r in recs:
        ff = np.asarray(r["forces_foot"])
        att = np.asarray(r["attached"])
        assert np.all(ff[~att] == 0)
        # margin is what the written forces hold: recomputed here from the file.
        hold = [i for i, m in enumerate(r["mode"]) if m in ("stance", "preload")]
        d = min([np.min((A @ ff[i] - p) / np.linalg.norm(A, axis=1)) for i in hold] + [r["tail_force"]])
        assert r["margin"] == pytest.approx(d, abs=1e-9)
        assert r["margin"] <= r["max_margin"] + 1e-9 if r["strategy"] == "least_effort" else True
        if r["label"] == "D":
            assert np.linalg.norm(ff[1]) <= 1e-6  # foot 2 lets go at the origin
        if r["label"] == "A":
            assert ff[1, 2] == pytest.approx(0.3, abs=1e-9)  # the requested preload
    assert s["max_abs_margin_minus_highs_N"] <= s["gap_bound_N"]
    # HiGHS' QP at every sample: the barrier's least effort lies above the exact optimum by at most
    # gap_bound_effort_N2 (~2e-5 N^2) on efforts of ~10 N^2 (2e-6 relative); 1e-5 leaves room for
    # HiGHS' own 1e-10 feasibility tolerances.
    assert s["highs_qp_failed"] == 0 and s["highs_qp_checked"] == 2 * s["samples_per_case"]
    assert s["max_rel_effort_minus_highs_qp"] <= 1e-5
    # trust-constr at one random sample per case: compared where it holds the constraints (1e-4, its
    # barrier's stopping tolerance at these scales), counted where it does not.
    assert s["trust_constr_checked"] + s["trust_constr_failed"] == 2
    assert s["trust_constr_checked"] == 0 or s["max_rel_effort_minus_trust_constr"] <= 1e-4
    assert s["max_eq_residual_N"] <= 1e-8 and s["flagged_points"] == 0
    assert s["max_least_minus_max_margin_effort_N2"] <= s["gap_bound_effort_N2"]
    with open(tmp_path / "fig11_speed.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["stride_hz", "min_margin_quasistatic", "min_margin_dynamic"] and len(rows) == 4
    dyn = np.array(rows[1:], float)[:, 2]
    assert np.all(np.diff(dyn) < 0) and 2.0 < s["zero_margin_stride_hz"] < 3.0  # inertia eats the margin
    for f in ("fig11.png", "fig11_tradeoff.png"):
        assert (tmp_path / f).stat().st_size > 10_000


def test_evaluate_labels_its_points():
    # Reference: gj.solve_margin on the same broadcast batch (one solve: the same numbers to rounding).
    inc, ang = np.array([[30.0], [120.0]]), gj.stickybot_angles(np.array([0.0, 40.0, 80.0]), 180.0)
    res = sweeps.evaluate(gj.stickybot(), TABLE_I_25, inc, ang, options=sweeps.RunOptions(progress=False))
    sol = gj.solve_margin(gj.stickybot(), TABLE_I_25, inc, ang)
    assert res["margin"].dims == ("point_0", "point_1") and res["margin"].shape == (2, 3)
    np.testing.assert_array_equal(res["incline_deg"].values, np.broadcast_to(inc, (2, 3)))
    np.testing.assert_array_equal(res["foot_angles_deg"].values, np.broadcast_to(ang, (2, 3, 4)))
    np.testing.assert_allclose(res["margin"].values, sol.margin, rtol=0, atol=1e-12)
    assert res.attrs["gap_bound"] == pytest.approx(float(np.max(sol.gap_bound)))


SHARD_SCRIPT = """
import jax, numpy as np
jax.config.update("jax_enable_x64", True)
import gecko_jax as gj
from gecko_jax.workflows import sweeps
assert len(jax.devices()) == 2, jax.devices()
rb = gj.stickybot(); ad = gj.DirectionalAdhesion(1.0, 25.0, 3.0)
import dataclasses
rng = np.random.default_rng(0)
inc = rng.uniform(0, 180, 301); ang = rng.uniform(-180, 180, (301, 4))
def opts(n, chunk):
    return sweeps.RunOptions(devices=n, chunk_size=chunk, progress=False)
def diff(one, two):
    d = np.max(np.abs(one["margin"].values - two["margin"].values))
    print(float(d), bool(np.all(one["converged"].values == two["converged"].values)))
diff(sweeps.evaluate(rb, ad, inc, ang, options=opts(1, 64)), sweeps.evaluate(rb, ad, inc, ang, options=opts(2, 64)))
# The robot-per-point path (grid axes that move the COM or change the surface).
spec = sweeps.GridSpec(rb, ad, {"com_dx": np.linspace(-0.1, 0.1, 7), "incline_deg": [30.0, 160.0], "f_max": [2.0, 3.0]})
diff(sweeps.grid(spec, opts(1, 8)), sweeps.grid(spec, opts(2, 8)))
# Warm starts along an orientation map's last axis (the scan's carries under shard_map).
warm = gj.Schedule(warm_start=True)
am = gj.AngleMap.stickybot()
axes = {"front": [0.0, 30.0], "rear": np.arange(0.0, 181.0, 20.0)}
spec = sweeps.GridSpec(rb, ad, axes, angle_map=am, incline_deg=90.0)
diff(sweeps.grid(spec, opts(1, 64)), sweeps.grid(spec, dataclasses.replace(opts(2, 64), schedule=warm)))
"""


@pytest.mark.full
def test_two_device_sharded_sweep_equals_one_device():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", SHARD_SCRIPT], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    for line in out.stdout.strip().splitlines():  # points of one robot, then robots per point
        diff, same = line.split()
        assert float(diff) <= 1e-12 and same == "True"
    assert len(out.stdout.strip().splitlines()) == 3


@pytest.mark.full
def test_gecko_sweep_cli_end_to_end(tmp_path):
    exe = os.path.join(os.path.dirname(sys.executable), "gecko-sweep")  # the installed console script
    cmd = [exe, "experiment=fig10", "experiment.axes.incline_deg.step=30", f"hydra.run.dir={tmp_path}", *SMALL]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "fig10.csv").exists() and (tmp_path / "summary.json").exists()
    # The entry point starts one host device per core before JAX does.
    assert json.load(open(tmp_path / "summary.json"))["host_devices"] == os.cpu_count()
    bad = subprocess.run(
        [exe, "robot.mass=-2", f"hydra.run.dir={tmp_path}"], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert bad.returncode != 0 and "robot.mass must be > 0" in bad.stderr


@pytest.mark.full
def test_multirun_and_comparison_plot(tmp_path):
    bindir = os.path.dirname(sys.executable)
    cmd = [
        os.path.join(bindir, "gecko-sweep"),
        "-m",
        "experiment=fig10",
        "experiment.axes.incline_deg.step=45",
        "experiment.check_points=4",
        "solver.progress=false",
        "adhesion.alpha_deg=15,25",
        f"hydra.sweep.dir={tmp_path}",
    ]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    # Each run computed what the library gives for its override (CSV rounding: 1e-6 N).
    for run, alpha in (("0", 15.0), ("1", 25.0)):
        got = np.loadtxt(tmp_path / run / "fig10.csv", delimiter=",", skiprows=1)
        # The direct margin calls, one curve at a time (not the grid's batching).
        inc = np.arange(0.0, 181.0, 45.0)
        adh = gj.DirectionalAdhesion(1.0, alpha, 3.0)
        for col, (rear, rb) in zip(
            FIG10_COLUMNS[1:],
            [
                (0.0, gj.stickybot()),
                (180.0, gj.stickybot()),
                (0.0, gj.stickybot(tail_position=None)),
                (180.0, gj.stickybot(tail_position=None)),
            ],
            strict=False,
        ):
            direct = gj.margin(rb, adh, inc, gj.stickybot_angles(0.0, np.full(5, rear)), lateral_internal=False)
            np.testing.assert_allclose(got[:, 1 + FIG10_COLUMNS[1:].index(col)], direct, atol=1e-6)
    from gecko_sweeps import compare

    compare.main([str(tmp_path)])
    assert (tmp_path / "comparison.png").stat().st_size > 10_000
    assert compare._labels([str(tmp_path / "0"), str(tmp_path / "1")]) == [
        "adhesion.alpha_deg=15",
        "adhesion.alpha_deg=25",
    ]


DEVICES_SCRIPT = """
import os, pytest
os.environ.pop("XLA_FLAGS", None)
import gecko_jax as gj
assert gj.use_host_devices(3) == 3
import jax
assert len(jax.devices()) == 3, jax.devices()
with pytest.raises(RuntimeError, match="already started with 3"):
    gj.use_host_devices(5)
assert gj.use_host_devices(5, strict=False) == 3
print("ok")
"""


def test_use_host_devices_before_and_after_jax_starts():
    out = subprocess.run([sys.executable, "-c", DEVICES_SCRIPT], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


@pytest.mark.full
def test_mixed_precision_sweep_equals_the_solver():
    # A hard-fuzz robot (6 feet within 0.05 x 0.10 m, 18 kg, mu 0.10, F_max 52 N) whose float32
    # solves flag every point near incline -59 deg, head-down. (The robot this test used before,
    # case 429, stopped flagging when the loop Cholesky's regularization moved onto the diagonal.)
    # Reference: gj.solve_margin(precision="mixed") at the same points (refined flags identical,
    # margins to 1e-12 N) and the float64 sweep at the refined points.
    from helpers import hard_fuzz_cases

    c = hard_fuzz_cases(21, 430)[413]
    inc = np.linspace(c.incline_deg - 2.0, c.incline_deg + 2.0, 9)
    ang = np.broadcast_to(c.angles_deg, (inc.size, c.robot.n_feet))
    mixed = sweeps.RunOptions(precision="mixed", chunk_size=4, progress=False)
    res = sweeps.evaluate(c.robot, c.adhesion, inc, ang, fields=("refined",), options=mixed)
    sol = gj.solve_margin(c.robot, c.adhesion, inc, ang, lateral_internal=True, precision="mixed")
    f32_settings = sweeps.RunOptions(settings=gj.BarrierSettings.for_dtype(np.float32), progress=False)
    f64 = sweeps.evaluate(c.robot, c.adhesion, inc, ang, options=f32_settings)
    r = res["refined"].values
    assert r.any(), "the sweep must exercise the re-solve"
    assert res.attrs["precision"] == "mixed" and res["margin"].dtype == np.float64
    np.testing.assert_array_equal(r, np.asarray(sol.refined))
    m = res["margin"].values
    np.testing.assert_allclose(m, np.asarray(sol.margin), rtol=0, atol=1e-12)
    np.testing.assert_allclose(m[r], f64["margin"].values[r], rtol=0, atol=1e-12)


def test_best_index_gives_ties_to_the_first_not_to_rounding():
    # Two poses tying to rounding (1e-15 N apart, either order) pick the first; a real difference
    # (above TIE_N = 1e-9 N) wins wherever it is; NaN (a flagged point) never wins.
    for eps in (1e-15, -1e-15):
        assert sweeps.best_index(np.array([0.1, 0.3, 0.3 + eps, 0.2])) == (1,)
    assert sweeps.best_index(np.array([0.3, 0.3 + 2e-9])) == (1,)
    assert sweeps.best_index(np.array([np.nan, 0.1, np.nan])) == (1,)
    m = np.array([[0.2, 0.5, 0.5 + 1e-14], [0.7 + 1e-13, 0.7, 0.1]])
    np.testing.assert_array_equal(sweeps.best_index(m, axis=1), [1, 0])
    assert sweeps.best_index(m) == (1, 0)


def test_a_small_grid_runs_in_one_call_of_its_own_size_compiled_for_latency():
    """RunOptions.for_points: a float64 grid that fits in one call of at most LATENCY_BATCH points
    takes one call of the next power of two (>= 8, a multiple of the devices), compiled for
    latency; a sweep of at most LATENCY_SWEEP_POINTS (not mixed precision) keeps its calls and
    compiles them with the latency options; anything else keeps its options. Reference for the
    numbers: gecko_jax.margin on the same 37 points, itself a latency call (the same loops and
    options, another padding), so equal to float64 rounding: 1e-12 N on margins of at most 1.4 N."""
    from gecko_jax.solve import LATENCY_BATCH

    o = sweeps.RunOptions(progress=False)
    n = o.devices
    small = o.for_points(37)
    assert small.chunk_size == -(-64 // n) * n and small.latency and not o.latency
    assert o.for_points(3).chunk_size == -(-8 // n) * n
    mid = o.for_points(LATENCY_BATCH + 1)
    assert mid == dataclasses.replace(o, compile_for_latency=True) and mid.latency
    assert o.for_points(sweeps.LATENCY_SWEEP_POINTS + 1) == o
    for other in (sweeps.RunOptions(dtype="float32"), sweeps.RunOptions(chunk_size=16)):
        assert other.for_points(37) == dataclasses.replace(other, compile_for_latency=True)
    mixed = sweeps.RunOptions(precision="mixed")
    assert mixed.for_points(37) == mixed and not mixed.for_points(37).latency
    spec = sweeps.GridSpec(gj.stickybot(), TABLE_I_25, {"incline_deg": np.arange(0.0, 181.0, 5.0)})
    ds = sweeps.grid(spec, o)
    ang = np.broadcast_to(spec.angle_map.angles({}), (37, 4))  # the grid's foot angles (no angle axis)
    direct = np.asarray(gj.margin(gj.stickybot(), TABLE_I_25, spec.axes["incline_deg"], ang))
    assert np.all(np.isfinite(direct))
    np.testing.assert_allclose(ds["margin"].values, direct, rtol=0, atol=1e-12)


def test_an_unknown_kind_is_refused_naming_every_known_kind():
    """The registry (gecko_sweeps.registry) is the one list of kinds: an unknown kind is a
    ConfigError naming each of them, not a fall-through to some runner."""
    from gecko_sweeps import registry
    from gecko_sweeps.schema import ConfigError

    with pytest.raises(ConfigError, match=r"experiment\.kind must be one of \(.*\); got 'fig12'") as err:
        compose_config(["experiment=fig8", "experiment.kind=fig12"])
    assert all(repr(k) in str(err.value) for k in registry.kinds())
    with pytest.raises(ConfigError, match=r"experiment\.kind must be one of .*'motor_sizing'.*; got 'fig12'"):
        registry.experiment("fig12")


def test_every_registered_kind_has_a_config_and_every_config_a_registered_kind():
    from omegaconf import OmegaConf

    from gecko_sweeps import registry

    kinds = {n: OmegaConf.load(os.path.join(CONFIGS, "experiment", f"{n}.yaml")).experiment.kind for n in EXPERIMENTS}
    assert sorted(set(kinds.values())) == sorted(registry.kinds())
    assert len(registry.kinds()) == len(set(registry.kinds()))


def test_a_kind_declared_twice_is_refused():
    import types

    from gecko_sweeps import grid_run, registry

    twin = types.ModuleType("twin")
    twin.EXPERIMENTS = (grid_run.EXPERIMENTS[0],)  # pyright: ignore[reportAttributeAccessIssue]
    with pytest.raises(ValueError, match=r"kind 'grid' is declared twice: in gecko_sweeps\.grid_run and twin"):
        registry.collect([grid_run, twin])
