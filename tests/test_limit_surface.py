"""Limit-surface toolkit: Minkowski sums by support functions, Eq. 1 fits, polyhedral feet in the solvers."""

import numpy as np
import pytest
from helpers import CONFIGS, random_cases

import gecko_jax as gj
from gecko_jax.model import limit_surface as L


def _box(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    A = np.vstack([np.eye(3), -np.eye(3)])
    return gj.PolyhedralLimit(A, np.r_[lo, -hi])


def _directions(k, seed=0):
    u = np.random.default_rng(seed).normal(size=(k, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def test_box_plus_box_is_a_box():
    s = L.minkowski_sum([_box([0, 0, 0], [1, 1, 1]), _box([-1, 0, 2], [1, 2, 3])])
    for u in _directions(30):
        expect = np.sum(np.maximum(u * [1, 1, 1], 0) + np.maximum(u * [-1, 0, 2], u * [1, 2, 3]))
        assert L.support(s, u) == pytest.approx(expect, abs=1e-9)


def test_support_functions_add_for_random_polytopes_and_rotations():
    rng = np.random.default_rng(1)
    parts = [L.from_points(rng.normal(size=(12, 3)) * [1, 2, 0.5] + rng.normal(size=3)) for _ in range(3)]
    angles = [0.0, 30.0, -75.0]
    s = L.minkowski_sum(parts, angles)
    for u in _directions(40, seed=2):
        h = sum(L.support(L.rotate(p, a), u) for p, a in zip(parts, angles, strict=False))
        assert L.support(s, u) == pytest.approx(h, abs=1e-7)  # Qhull's facet round-off


def test_rotation_by_90_maps_lateral_to_tangential():
    box = _box([0, 0, 0], [1, 2, 3])
    r = L.rotate(box, 90.0)
    # A toe rotated by +90 deg: its T axis is the foot's -L axis.
    assert L.support(r, [-1, 0, 0]) == pytest.approx(2.0)
    assert L.support(r, [0, 1, 0]) == pytest.approx(1.0)


def test_eq1_toes_sum_unbounded_in_compression_with_exact_bounded_support():
    toe = L.from_eq1(0.75, 25.0, 7.0)
    angles = [-45.0, -15.0, 15.0, 45.0]
    foot = L.minkowski_sum([toe] * 4, angles)
    # No cap facet survives: compression is unbounded again, like each toe.
    assert np.isinf(L.support(foot, [0, 0, 1]))
    assert np.all(np.asarray(foot.A)[:, 2] >= -1e-12)
    finite = 0
    for u in _directions(300, seed=3):
        h = sum(L.support(L.rotate(toe, a), u) for a in angles)
        hs = L.support(foot, u)
        if np.isfinite(h):
            finite += 1
            assert hs == pytest.approx(h, abs=1e-5)
        else:
            assert np.isinf(hs)
    assert finite >= 30
    # Rotated toes widen the foot laterally: at the same adhesion, more lateral force.
    toe_ln = L.cross_section(toe, "T", 2.0, cap=5.0)
    foot_ln = L.cross_section(foot, "T", 8.0, cap=20.0)

    def lat(poly, fn):
        return np.interp(fn, *zip(*sorted((y, x) for x, y in poly if x >= 0), strict=False))

    assert lat(foot_ln, 0.0) > 4 * lat(toe_ln, 0.0)


def test_fit_recovers_eq1_parameters():
    A, p = L.eq1_rows(0.75, 25.0, 7.0)
    pts, _ = L.boundary_points(lambda f: L.signed_distance(f, A, p), [0, 2.8, 0.7], L.sphere_directions(400))
    pts = pts + np.random.default_rng(1).normal(0, 0.04, pts.shape)
    fit = L.fit_eq1(pts, bootstrap=30)
    # Noise 0.04 N on forces of a few N: parameters within ~5 bootstrap SEs or 2%.
    assert fit.mu == pytest.approx(0.75, abs=max(5 * fit.se_mu, 0.015))
    assert fit.alpha_deg == pytest.approx(25.0, abs=max(5 * fit.se_alpha_deg, 0.5))
    assert fit.f_max == pytest.approx(7.0, abs=max(5 * fit.se_f_max, 0.14))
    assert fit.mean_abs_error < 0.05  # about the noise's mean |N(0, 0.04)| = 0.032 N


def test_fit_of_nonlinear_patch_is_in_the_papers_range():
    pts, path, _ = L.synthetic_experiment()
    assert pts.shape == (900, 3)
    fit = L.fit_eq1(pts, groups=path, bootstrap=20)
    print(
        f"synthetic patch fit: mu={fit.mu:.3f} alpha*={fit.alpha_deg:.2f} F_max={fit.f_max:.2f} "
        f"mean error {fit.mean_abs_error:.3f} N (paper: 0.3 N)"
    )
    # Got 0.25 N; the paper reports 0.3 N for a DPS patch.
    assert 0.1 <= fit.mean_abs_error <= 0.5
    assert fit.mu == pytest.approx(0.75, abs=0.05) and fit.alpha_deg == pytest.approx(25.0, abs=3.0)


@pytest.mark.full
@pytest.mark.parametrize("lateral", [True, False])
def test_polyhedral_foot_in_margin_agrees_with_lp(lateral):
    toe = L.from_eq1(0.75, 25.0, 7.0)
    foot = L.minkowski_sum([toe] * 4, [-45.0, -15.0, 15.0, 45.0])
    # 26 rows per foot: t_final = 1e5 keeps the gap bound m/t <= 157/1e5 < 2e-3 N.
    settings = gj.BarrierSettings(t_final=1e5)
    for c in random_cases(seed=99, count=30, lateral_internal=lateral):
        sol = gj.solve_margin(c.robot, foot, c.incline_deg, c.angles_deg, lateral_internal=lateral, settings=settings)
        exact = gj.lp_margin(c.robot, foot, c.incline_deg, c.angles_deg, lateral_internal=lateral)
        assert bool(sol.converged)
        assert -1e-9 <= exact - float(sol.margin) <= min(float(sol.gap_bound), 2e-3)


def test_eq1_polyhedron_equals_directional_adhesion_in_solvers():
    rb = gj.stickybot()
    ang = np.asarray(gj.stickybot_angles(20.0, 150.0))
    a = gj.margin(rb, gj.DirectionalAdhesion(1.0, 25.0, 3.0), 120.0, ang)
    b = gj.margin(rb, L.from_eq1(1.0, 25.0, 3.0), 120.0, ang)
    assert float(a) == pytest.approx(float(b), abs=1e-12)


@pytest.mark.parametrize(
    "content, match",
    [
        ("F_L,F_T\n1,2\n", r"missing column\(s\) \['F_N'\]"),
        ("F_L,F_T,F_N\n1,2,abc\n1,2,3\n1,2,3\n1,2,3\n", r"line 2: non-numeric"),
        ("F_L,F_T,F_N\n1,2,3\n1,2,4\n", r"needs at least 4"),
        ("F_L,F_T,F_N\n1,2,nan\n1,2,3\n1,2,3\n1,2,3\n", r"must be finite"),
    ],
)
def test_bad_csv_gives_clear_error(tmp_path, content, match):
    f = tmp_path / "forces.csv"
    f.write_text(content)
    with pytest.raises(ValueError, match=match):
        L.load_failure_csv(f)


def test_csv_round_trip(tmp_path):
    pts, path, trial = L.synthetic_experiment(paths=20, repeats=2)
    f = tmp_path / "forces.csv"
    rows = ["F_L,F_T,F_N,trial,path"] + [
        f"{a},{b},{c},{t},{q}" for (a, b, c), t, q in zip(pts, trial, path, strict=False)
    ]
    f.write_text("\n".join(rows) + "\n")
    got, t2, p2 = L.load_failure_csv(f)
    np.testing.assert_allclose(got, pts)
    assert np.array_equal(t2, trial) and np.array_equal(p2, path)


def test_limit_surface_experiment_outputs(tmp_path):
    import json

    from hydra import compose, initialize_config_dir

    from gecko_sweeps.run import run_experiment
    from gecko_sweeps.schema import validate

    with initialize_config_dir(config_dir=CONFIGS, version_base="1.3"):
        cfg = validate(
            compose(
                config_name="config",
                overrides=[
                    "experiment=limit_surface",
                    "experiment.limit_surface.bootstrap=5",
                    "experiment.limit_surface.paths=120",
                ],
            )
        )
    run_experiment(cfg, str(tmp_path))
    r = json.load(open(tmp_path / "limit_surface.json"))
    for k in ("mu", "alpha_deg", "f_max", "mean_abs_error", "se_mu", "se_alpha_deg", "se_f_max"):
        assert np.isfinite(r["patch_fit"][k])
    assert np.asarray(r["toe"]["A"]).shape[1] == 3 and len(r["toe"]["p"]) == len(r["toe"]["A"])
    assert np.asarray(r["foot"]["A"]).shape[1] == 3 and len(r["foot"]["p"]) == len(r["foot"]["A"])
    assert r["toe_angles_deg"] == [-45.0, -15.0, 15.0, 45.0]
    assert set(r["foot_fit"]) >= {"mu", "alpha_deg", "f_max"}
    for name in ("limit_surface_tn.png", "limit_surface_ln.png", "limit_surface_3d.png"):
        assert (tmp_path / name).stat().st_size > 10_000
