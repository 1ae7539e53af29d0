"""Terrain (gecko_jax.model.terrain) and its experiments: today's flat wall as the corner's limit, random
non-coplanar scenes against HiGHS (a fuzz), and terrain.json's documented fields re-checked.

References: HiGHS through ``reference.lp_scene`` (its own LP from a scene's arrays). Tolerance: a
converged smoothed margin lies in ``[d* - gap_bound, d*]`` (the barrier's duality-gap bound m/t),
plus 1e-9 N for HiGHS' tolerance; anything else must be flagged.
"""

import json

import jax
import numpy as np
import pytest
from helpers import compose_config

import gecko_jax as gj
from gecko_jax.model import scene, terrain
from gecko_jax.solve import reference
from gecko_sweeps.run import run_experiment

HIGHS_TOL = 1e-9
PLAIN = gj.DirectionalAdhesion(1.0, 25.0, 3.0)


def test_flat_corner_is_the_wall_and_foot_frames_match():
    rb = gj.stickybot()
    ang = np.array([-20.0, 20.0, 180.0, -180.0])
    flat = terrain.corner_scene(rb, PLAIN, 180.0, foot_angles_deg=ang)
    a = float(gj.scene_margin(flat))
    b = float(gj.margin(rb, PLAIN, 90.0, ang))
    assert abs(a - b) <= 1e-9
    np.testing.assert_allclose(
        terrain.foot_frame([0, 0, 1], [0, 1, 0], 37.0), scene.foot_rotation(np.deg2rad(37.0)), atol=1e-15
    )
    with pytest.raises(ValueError, match="corner_deg"):
        terrain.corner_scene(rb, PLAIN, 200.0)
    with pytest.raises(ValueError, match="radius"):
        terrain.pole_scene(rb, PLAIN, 0.0, 90.0)


def test_rough_normals_lie_in_their_cone():
    rng = np.random.default_rng(0)
    sc = terrain.rough_scenes(gj.stickybot(), PLAIN, 25.0, 200, rng)
    N = np.stack([np.asarray(c.rotation)[:, :, 2] for c in sc.contacts[:4]], 1)  # (200, 4, 3)
    assert N.shape == (200, 4, 3)
    assert np.all(N[..., 2] >= np.cos(np.deg2rad(25.0)) - 1e-12)
    assert N[..., 2].min() < np.cos(np.deg2rad(20.0))  # the cap is filled, not only its centre


def _random_scene(rng, support_tail):
    """Five contacts on their own facets (normals within 60 deg of +Z), mixed models, gravity anywhere."""
    models = [
        PLAIN.replace(fn_max=float(rng.uniform(2, 6))),
        PLAIN.replace(alpha_deg=float(rng.uniform(10, 40)), fn_max=4.0),
        gj.Microspine(f_max=float(rng.uniform(1, 5)), fn_max=4.0),
        gj.Coulomb(float(rng.uniform(0.3, 1.2)), 6, 5.0),
    ]
    while True:
        ang = np.sort(rng.uniform(0, 2 * np.pi, 4))
        xy = np.stack([rng.uniform(0.05, 0.15) * np.cos(ang), rng.uniform(0.08, 0.2) * np.sin(ang)], 1)
        if np.linalg.svd(xy - xy.mean(0), compute_uv=False)[-1] > 0.04:
            break
    cs = []
    normals = terrain.cone_normals(rng, 60.0, (4,))
    for i in range(4):
        pos = np.array([xy[i, 0], xy[i, 1], rng.uniform(-0.06, 0.02)])
        R = terrain.foot_frame(normals[i], rng.normal(size=3) + [0, 2.0, 0], rng.uniform(-90, 90))
        cs.append(scene.contact(models[i], pos, R, name=f"c{i}"))
    cs.append(scene.contact(gj.Unilateral(), [0.0, -0.4, -0.02], margin_rows=not support_tail, name="tail"))
    g = rng.normal(size=3)
    g[2] = -abs(g[2])  # gravity with a component into the mean surface or along it
    return scene.Scene(tuple(cs), g / np.linalg.norm(g), float(rng.uniform(0.05, 2.0)))


@pytest.mark.full
@pytest.mark.parametrize("support_tail", [False, True])
def test_fuzz_noncoplanar_scenes_float64(support_tail):
    rng = np.random.default_rng(20261216 + int(support_tail))
    scenes = [_random_scene(rng, support_tail) for _ in range(500)]
    batch = scene.stack_scenes(scenes)
    sol = gj.solve_scene(batch)
    ref = np.array([reference.lp_scene(s).margin for s in scenes])
    m, conv, gap = np.asarray(sol.margin), np.asarray(sol.converged), np.asarray(sol.gap_bound)
    ok = np.isfinite(ref)
    assert ok.mean() > 0.9 and np.all(~conv[~ok])
    # Zero wrong-and-unflagged: every converged point inside [d* - gap, d*]; the bracket always holds.
    c = conv & ok
    assert np.all(m[c] <= ref[c] + HIGHS_TOL) and np.all(m[c] >= ref[c] - gap[c] - HIGHS_TOL)
    lo, up = np.asarray(sol.lower), np.asarray(sol.upper)
    assert np.all(lo[ok] <= ref[ok] + 1e-8) and np.all(up[ok] >= ref[ok] - 1e-8)
    assert np.mean(~conv[ok]) <= 0.01
    assert np.ptp(ref[ok]) > 0.3  # the scenes differ: a fuzz, not one case


@pytest.mark.full
def test_terrain_experiments_write_documented_cases(tmp_path):
    for name, extra in (
        ("corner", ["experiment.terrain.corner_deg.step=30"]),
        (
            "rough",
            [
                "experiment.terrain.samples=40",
                "experiment.terrain.cone_deg=[0,20,40]",
                "experiment.terrain.highs_checks=5",
            ],
        ),
    ):
        cfg = compose_config([f"experiment={name}", "solver.progress=false", f"out_dir={tmp_path}", *extra])
        s = run_experiment(cfg, str(tmp_path / name))
        assert s["flagged_points"] == 0 and s["max_highs_outside_gap_N"] == 0.0 and s["highs_checked"] >= 8
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    data = json.loads((tmp_path / "terrain.json").read_text())
    assert (tmp_path / "terrain.png").stat().st_size > 10_000
    names = [c["name"] for c in data["cases"]]
    assert sum(n.startswith("rough") for n in names) >= 20 and any(n.startswith("corner") for n in names)
    for case in data["cases"][:: max(1, len(data["cases"]) // 12)]:
        g = np.asarray(case["gravity_body"])
        assert g.shape == (3,) and abs(np.linalg.norm(g) - 1) < 1e-9
        for c in case["contacts"]:
            R = np.asarray(c["rotation"])
            assert np.abs(R.T @ R - np.eye(3)).max() < 1e-9
            A, p, f = np.asarray(c["rows"]), np.asarray(c["p"]), np.asarray(c["force"])
            assert A.shape == (len(p), 3) and np.asarray(c["force_basis"]).shape[0] == 3
            assert c["model"] in ("directional_adhesion", "microspine", "unilateral", "coulomb", "polyhedral")
            # The stored force holds the stored margin (less the certified lower bound's rounding) on margin rows.
            if c["margin_rows"] is True:
                dist = (A @ f - p) / np.linalg.norm(A, axis=1)
                assert dist.min() >= case["margin"] - 1e-6
        sc = scene.scene_from_dict(case)
        ref = reference.lp_scene(jax.tree_util.tree_map(np.asarray, sc)).margin
        assert case["margin"] <= ref + HIGHS_TOL and case["margin"] >= ref - case["gap_bound"] - HIGHS_TOL
