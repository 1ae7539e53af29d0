"""Design studies: objective gradient vs finite differences, feasibility, improvement, config errors."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import CONFIGS
from hypothesis import given, settings
from hypothesis import strategies as st

from gecko_jax.analyses import design as D

SPACE = D.DesignSpace(inclines_deg=(90.0, 150.0))


def test_objective_gradient_matches_central_differences():
    d = D.Design(
        jnp.array([[0.07, 0.12], [0.09, -0.13]]),
        jnp.array([[10.0, 170.0], [-20.0, 160.0]]),
        jnp.asarray(20.0),
        jnp.asarray(-0.4),
    )
    g = jax.grad(lambda x: D.objective(SPACE, x))(d)

    def f(x):
        return float(D.objective(SPACE, x))

    # Central differences, steps 1e-6 m / 1e-5 deg: the barrier optimum is solved
    # to a Newton decrement ~1e-11, so truncation O(h^2) dominates; 1e-5 relative suffices.
    for name, h in (("xy", 1e-6), ("angles", 1e-5), ("alpha", 1e-5), ("tail_y", 1e-6)):
        x = np.asarray(getattr(d, name), float)
        fd = np.zeros_like(x)
        for idx in np.ndindex(x.shape):
            e = np.zeros_like(x)
            e[idx] = h
            fd[idx] = (
                f(dataclasses.replace(d, **{name: jnp.asarray(x + e)}))
                - f(dataclasses.replace(d, **{name: jnp.asarray(x - e)}))
            ) / (2 * h)
        np.testing.assert_allclose(np.asarray(getattr(g, name)), fd, rtol=1e-5, atol=1e-7, err_msg=name)
        assert np.abs(fd).max() > 1e-5, name


def test_softmin_bounds():
    v = jnp.array([0.3, 0.1, 0.5])
    s = float(D.softmin(v, 0.02))
    assert 0.1 - 0.02 * np.log(3) <= s <= 0.1


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-0.3, 0.3), min_size=4, max_size=4), st.floats(0.0, 60.0), st.floats(-1.0, 0.0))
def test_projection_is_feasible(xy, alpha, tail):
    d = D.Design(jnp.asarray(np.reshape(xy, (2, 2))), jnp.zeros((2, 2)), jnp.asarray(alpha), jnp.asarray(tail))
    assert D.constraint_violation(SPACE, D.project(SPACE, d)) <= 0


@pytest.mark.full
def test_small_study_end_to_end_improves_exact_worst_case():
    rng = np.random.default_rng(4)
    start = D.random_design(SPACE, rng)
    best, log = D.optimize(SPACE, start, steps=15, learning_rate=0.02, log_every=5)
    assert D.constraint_violation(SPACE, best) <= 0
    assert log[0]["step"] == 0 and log[-1]["step"] == 15
    exact_start = np.min(D.exact_margins(SPACE, D.project(SPACE, start)))
    exact_best = np.min(D.exact_margins(SPACE, best))
    assert exact_best > exact_start + 1e-3, (exact_start, exact_best)
    # The log's exact values are the HiGHS margins of the logged designs.
    assert log[0]["exact_worst"] == pytest.approx(exact_start, abs=1e-9)


def test_every_start_reuses_one_compiled_step():
    """optimize's Adam step is compiled once per design space and settings: a second start
    (with another learning rate) and a fixed-geometry run (the baseline's angles) add no
    compilation, and the fixed geometry stays put."""
    rng = np.random.default_rng(5)
    before = D._adam_step._cache_size()
    D.optimize(SPACE, D.random_design(SPACE, rng), steps=2, log_every=2)
    once = D._adam_step._cache_size()
    D.optimize(SPACE, D.random_design(SPACE, rng), steps=2, log_every=2, learning_rate=0.03)
    start = D.project(SPACE, D.random_design(SPACE, rng))
    fixed, _ = D.optimize(SPACE, start, steps=3, log_every=3, fixed_geometry=True)
    assert D._adam_step._cache_size() == once <= before + 1
    for field in ("xy", "tail_y"):  # the optimizer's scale is 1 for these: bit for bit
        np.testing.assert_array_equal(np.asarray(getattr(fixed, field)), np.asarray(getattr(start, field)))
    # alpha* goes through the optimizer's scale of 1/100 and back: two roundings.
    np.testing.assert_allclose(np.asarray(fixed.alpha), np.asarray(start.alpha), rtol=4.5e-16)
    assert not np.array_equal(np.asarray(fixed.angles), np.asarray(start.angles))


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(inclines_deg=()), "at least one task"),
        (dict(inclines_deg=(90.0,), envelope=(0.02, 0.02), min_spacing=0.05), "excludes every layout"),
        (dict(inclines_deg=(90.0,), alpha_range=(10.0, 95.0)), r"alpha_range must satisfy 0 < lo <= hi < 90"),
        (dict(inclines_deg=(90.0,), alpha_range=(0.0, 20.0)), r"alpha_range must satisfy"),
        (dict(inclines_deg=(90.0,), temperature=0.0), "temperature must be > 0"),
        (dict(inclines_deg=(90.0,), min_spacing=-0.01), "min_spacing must be >= 0"),
    ],
)
def test_bad_design_space_raises(kw, match):
    with pytest.raises(ValueError, match=match):
        D.DesignSpace(**kw)


@pytest.mark.full
def test_design_experiment_writes_documented_outputs(tmp_path):
    from hydra import compose, initialize_config_dir

    from gecko_sweeps.run import run_experiment
    from gecko_sweeps.schema import validate

    with initialize_config_dir(config_dir=CONFIGS, version_base="1.3"):
        cfg = validate(
            compose(
                config_name="config",
                overrides=[
                    "experiment=design_overhang",
                    "experiment.design.inclines_deg=[90.0,180.0]",
                    "experiment.design.steps=6",
                    "experiment.design.starts=1",
                    "experiment.design.angle_starts=1",
                    "experiment.design.log_every=3",
                    "solver.progress=false",
                ],
            )
        )
    s = run_experiment(cfg, str(tmp_path))
    r = json.load(open(tmp_path / "design_overhang.json"))
    assert np.asarray(r["foot_positions"]).shape == (4, 3)
    assert np.asarray(r["foot_angles_deg"]).shape == (2, 4)
    for k in (
        "tail_position",
        "mass",
        "mu",
        "alpha_deg",
        "f_max",
        "inclines_deg",
        "margin_smoothed",
        "margin_lp",
        "baseline_margin_lp",
    ):
        assert k in r
    assert r["constraint_violation"] <= 0
    # Every smoothed margin reported is re-checked by HiGHS and lies within m/t below it.
    assert np.all(np.asarray(r["margin_lp"]) - np.asarray(r["margin_smoothed"]) >= -1e-9)
    assert np.all(np.asarray(r["margin_lp"]) - np.asarray(r["margin_smoothed"]) <= 17 / 2e4)
    assert (tmp_path / "design_overhang.png").exists()
    assert s["gradient_evaluations"] > 0


@pytest.mark.parametrize(
    "override, match",
    [
        ("experiment.design.inclines_deg=[]", r"experiment\.design\.inclines_deg must list"),
        ("experiment.design.alpha_range=[10.0,95.0]", r"experiment\.design\.alpha_range"),
        ("experiment.design.envelope=[0.0,0.1]", r"experiment\.design\.envelope"),
    ],
)
def test_bad_design_config_names_the_key(override, match):
    from hydra import compose, initialize_config_dir

    from gecko_sweeps.schema import validate

    with initialize_config_dir(config_dir=CONFIGS, version_base="1.3"):
        with pytest.raises(Exception, match=match):
            validate(compose(config_name="config", overrides=["experiment=design_overhang", override]))


def test_envelope_excluding_layouts_fails_at_start():
    from hydra import compose, initialize_config_dir

    from gecko_sweeps.schema import validate

    with initialize_config_dir(config_dir=CONFIGS, version_base="1.3"):
        with pytest.raises(Exception, match=r"experiment\.design\.envelope .* excludes every layout"):
            validate(
                compose(
                    config_name="config",
                    overrides=["experiment=design_overhang", "experiment.design.envelope=[0.02,0.02]"],
                )
            )


def _design_scene(space, design, task):
    """One task's scene of a design, built from the design's plain numbers (not from D.build's arrays)."""
    import gecko_jax as gj
    from gecko_jax.model import scene as sc

    robot, adh, ang = D.build(space, design)
    rb = gj.Robot(np.asarray(robot.foot_positions), float(space.mass), np.asarray(robot.tail_position))
    limit = gj.DirectionalAdhesion(space.mu, float(adh.alpha_deg), space.f_max)
    s = sc.from_robot(
        rb, limit, space.inclines_deg[task], np.asarray(ang)[task], lateral_internal=space.lateral_internal
    )
    return jax.tree_util.tree_map(np.asarray, s)


@pytest.mark.full
def test_optimize_committed_raises_the_committed_probability_checked_by_slsqp():
    """Adam on sum_tasks log P(hold) (the committed probability, 20% spread in F_max) from StickyBot's
    geometry: the best iterate is never worse than the start, and its log P per task is SLSQP's with
    the exact log Phi on the scene rebuilt from the design (1e-6: SLSQP's ftol 1e-14, our bound ~2e-9)."""
    import gecko_jax as gj
    from gecko_jax.analyses import risk
    from gecko_jax.solve import reference

    space = D.DesignSpace(inclines_deg=(90.0, 135.0), lateral_internal=False, tail_range=None)
    fp = np.asarray(gj.stickybot().foot_positions)
    start = D.Design(jnp.asarray(fp[[0, 3], :2]), jnp.zeros((2, 2)), jnp.asarray(25.0), jnp.asarray(-0.47))
    ang, _, _ = D.grid_angles(space, start, 15.0)
    start = dataclasses.replace(start, angles=jnp.asarray(ang))
    best, log = D.optimize_committed(space, start, 0.2, steps=6, learning_rate=0.01)
    assert log[0]["sum_log_p"] is not None and len(log) == 7
    got = np.asarray(D.committed_log_p(space, best, 0.2))
    assert np.sum(got) >= log[0]["sum_log_p"] - 1e-12
    assert np.sum(got) > log[0]["sum_log_p"] + 1e-3  # it moved: the start is not a stationary point
    for task in range(space.n_tasks):
        s = _design_scene(space, best, task)
        ref = reference.slsqp_committed(s, risk.strength_std(s, 0.2 * space.f_max))
        np.testing.assert_allclose(got[task], ref, atol=1e-6)
