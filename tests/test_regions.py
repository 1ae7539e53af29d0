"""Exact robust support regions and load capacities (gecko_jax.analyses.regions).

References:
* HiGHS, through ``reference.lp_support`` / ``lp_capacity``: their own LPs over body-frame forces,
  with the load's wrench written from the mechanics (not from regions' rows). Tolerance 1e-6 m on a
  polygon's support function (the issue's; HiGHS' and our exact solve each hold rows to ~1e-9) and
  1e-6 in a capacity's unit (N, kg, m/s^2).
* pypoman 2.0 (Caron's Bretl-Lall projection, cvxopt LPs): the static-equilibrium polygon (floor 0,
  Coulomb pyramids) of a non-coplanar stance. Tolerance 1e-6 m on support values (pypoman's
  projection stops on its own area test; its vertices are LP solutions to ~1e-8).
* The margin solver itself: an inner vertex's COM, re-solved exactly, keeps margin >= floor to
  1e-7 N (the exact solve's bracket tolerance).
* Central finite differences for gradients: step 1e-6, tolerance 1e-5 relative (an LP value is
  piecewise linear; the step stays within one basis, so the truncation error is rounding only).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import compose_config
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import gecko_jax as gj
from gecko_jax.analyses import capacity, polygons, regions
from gecko_jax.model import scene as sc
from gecko_jax.solve import reference

# One worker takes every test here: they share two compilations (the support LP and the capacity LP
# of StickyBot's structure), which a second worker would repeat.
pytestmark = pytest.mark.xdist_group("regions")

SUPPORT_TOL = 1e-6
FOOT = gj.DirectionalAdhesion(mu=1.0, alpha_deg=25.0, f_max=3.0)


def _np(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def stickybot_scene(incline, front=0.0, rear=90.0):
    return _np(sc.from_robot(gj.stickybot(), FOOT, incline, gj.stickybot_angles(front, rear)))


def _ref_directions(n=24):
    a = 2 * np.pi * (np.arange(n) + 0.37) / n  # off the solver's own directions
    return np.stack([np.cos(a), np.sin(a)], 1)


@pytest.fixture(scope="module")
def overhang():
    s = stickybot_scene(135.0)
    return s, regions.region(s, floor=0.1)


def test_region_polygons_bracket_the_highs_support_function(overhang):
    s, R = overhang
    assert R.status == "ok" and R.converged.all()
    assert R.gap <= R.tol * R.area_outer
    assert R.area_inner > 0
    for u in _ref_directions():
        h = reference.lp_support(s, u, R.plane, R.box, R.floor).value
        # inner inside (every vertex), outer outside (its support >= HiGHS'), both close to it
        assert np.max(R.inner @ u) <= h + SUPPORT_TOL
        assert np.max(R.outer @ u) >= h - SUPPORT_TOL
    # the supporting lines themselves, in the directions solved
    for k in range(0, len(R.directions), 2):
        h = reference.lp_support(s, R.directions[k], R.plane, R.box, R.floor).value
        assert R.support_lower[k] - SUPPORT_TOL <= h <= R.support_upper[k] + SUPPORT_TOL
        assert R.support_upper[k] - R.support_lower[k] <= SUPPORT_TOL


@pytest.mark.full
def test_inner_vertices_resolved_hold_the_floor(overhang):
    s, R = overhang
    coms = R.com(R.inner)
    batch = sc.stack_scenes([_np(regions.shift_com(s, c)) for c in coms])
    sol = gj.solve_scene(batch, settings=gj.BarrierSettings.exact())
    assert np.all(sol.converged)
    assert np.min(sol.margin) >= R.floor - 1e-7
    # and the region is tight: a COM a little outside the outer polygon loses the floor
    centre = R.inner.mean(0)
    far = centre + 1.05 * (R.outer[np.argmax(np.linalg.norm(R.outer - centre, axis=1))] - centre)
    out = gj.solve_scene(_np(regions.shift_com(s, R.com(far))), settings=gj.BarrierSettings.exact())
    assert float(out.lower) < R.floor


@pytest.mark.full
def test_region_area_gradient_matches_finite_differences(overhang):
    s, R = overhang
    # Off the axes: a direction normal to one of the region's edges has a face of optima, where the
    # support value is not differentiable in the direction (nor always certified: it is then flagged).
    a = 2 * np.pi * (np.arange(16) + 0.29) / 16
    dirs = np.stack([np.cos(a), np.sin(a)], 1)

    def area(pos0, mass):
        c0 = s.contacts[0].replace(position=pos0)
        return regions.region_area(s.replace(contacts=(c0,) + s.contacts[1:], mass=mass), dirs, box=R.box, floor=0.1)

    p0, m0 = jnp.asarray(s.contacts[0].position), jnp.asarray(s.mass)
    gp, gm = jax.grad(area, argnums=(0, 1))(p0, m0)
    h = 1e-6
    fd = [(area(p0.at[i].add(h), m0) - area(p0.at[i].add(-h), m0)) / (2 * h) for i in range(2)]
    fdm = (area(p0, m0 + h) - area(p0, m0 - h)) / (2 * h)
    np.testing.assert_allclose(np.asarray(gp[:2]), np.asarray(fd), rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(float(gm), float(fdm), rtol=1e-5, atol=1e-9)
    # the 16-direction outer area bounds the refined region's area from above
    assert float(area(p0, m0)) >= R.area_inner - 1e-9


CAPACITY_CASES = [
    ("force", dict(direction=[0.0, 0.0, -1.0], point=[0.0, 0.1, 0.0])),
    ("payload", dict(point=[0.0, 0.05, 0.0])),
    ("acceleration", dict(direction=[0.0, 1.0, 0.0])),
]


@pytest.fixture(scope="module")
def inclines():
    inc = np.array([0.0, 60.0, 90.0, 120.0, 150.0])
    return inc, stickybot_scene(inc)


@pytest.mark.parametrize("kind,kw", CAPACITY_CASES, ids=[c[0] for c in CAPACITY_CASES])
def test_capacity_against_highs(inclines, kind, kw):
    inc, s = inclines
    cap = 50.0
    c = capacity.capacity(s, kind, floor=0.1, cap=cap, **kw)
    flat = _np(sc.broadcast_flat(s, (len(inc),)))
    for i in range(len(inc)):
        ref = reference.lp_capacity(_np(sc.take(flat, i)), kind, floor=0.1, cap=cap, **kw)
        assert ref.status == 0
        if c.unbounded[i]:
            assert ref.value >= cap - 1e-6
            continue
        assert c.converged[i]
        assert abs(float(c.value[i]) - ref.value) <= 1e-6
        assert c.lower[i] - 1e-6 <= ref.value <= c.upper[i] + 1e-6
    # the limiting row binds: its distance at the optimum is the floor (a margin row) or 0 (a hard row)
    for i in range(len(inc)):
        if c.unbounded[i]:
            assert c.limiting_contact[i] == -1
            continue
        j, r = int(c.limiting_contact[i]), int(c.limiting_row[i])
        cj = _np(sc.take(flat, i)).contacts[j]
        a, p = np.asarray(cj.A)[r], float(np.asarray(cj.p)[r])
        dist = (a @ np.asarray(c.forces)[i, j] - p) / np.linalg.norm(a)
        assert abs(dist - (0.1 if cj.margin_rows[r] else 0.0)) <= 1e-6


@pytest.mark.full
def test_capacity_gradients_match_finite_differences():
    s = stickybot_scene(90.0)
    h = 1e-6

    def tool(p, mass, point):
        c0 = s.contacts[0].replace(position=p)
        one = s.replace(contacts=(c0,) + s.contacts[1:], mass=mass)
        return capacity.capacity(
            one, "force", direction=jnp.array([0.0, 0.0, -1.0]), point=point, floor=0.1, cap=50.0
        ).value

    p0, m0, r0 = jnp.asarray(s.contacts[0].position), jnp.asarray(0.45), jnp.array([0.0, 0.1, 0.0])
    g = jax.grad(tool, argnums=(0, 1, 2))(p0, m0, r0)
    fd_p = [(tool(p0.at[i].add(h), m0, r0) - tool(p0.at[i].add(-h), m0, r0)) / (2 * h) for i in range(3)]
    fd_m = (tool(p0, m0 + h, r0) - tool(p0, m0 - h, r0)) / (2 * h)
    fd_r = [(tool(p0, m0, r0.at[i].add(h)) - tool(p0, m0, r0.at[i].add(-h))) / (2 * h) for i in range(3)]
    # atol 1e-6 N per unit: the dual multipliers behind the envelope gradient are exact to ~1e-8
    # relative, on gradients of size 1-10.
    np.testing.assert_allclose(np.asarray(g[0]), np.asarray(fd_p), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(float(g[1]), float(fd_m), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(g[2]), np.asarray(fd_r), rtol=1e-5, atol=1e-6)


def _noncoplanar_stance():
    """Four Coulomb feet at different heights on surfaces tilted up to 25 deg, gravity -z (level ground).

    The normal cap (500 N, 25 times the weight) keeps the force polytope bounded, as cdd needs."""
    mu = gj.Coulomb(mu=0.6, fn_max=500.0)
    pos = [(0.12, 0.1, -0.10), (-0.12, 0.1, -0.06), (-0.1, -0.12, -0.12), (0.1, -0.1, -0.08)]
    tilt = [(10.0, 0.0), (0.0, 25.0), (-15.0, 5.0), (5.0, -20.0)]
    cs = []
    for i, (p, (rx, ry)) in enumerate(zip(pos, tilt, strict=True)):
        ax, ay = np.deg2rad(rx), np.deg2rad(ry)
        n = np.array([np.sin(ay), -np.sin(ax) * np.cos(ay), np.cos(ax) * np.cos(ay)])
        cs.append(sc.contact(mu, np.asarray(p), sc.frame_from_normal(n, np.array([0.0, 1.0, 0.0])), name=f"f{i}"))
    return _np(sc.Scene(tuple(cs), np.array([0.0, 0.0, -1.0]), 2.0))


@pytest.mark.full
def test_static_equilibrium_polygon_equals_pypoman():
    pypoman = pytest.importorskip("pypoman")
    s = _noncoplanar_stance()
    box = np.array([-0.6, 0.6, -0.6, 0.6])
    R = regions.region(s, box=box, floor=0.0, tol=1e-4, max_rounds=20)
    assert R.status == "ok" and not R.any_clipped
    # pypoman gets the polyhedron over x = (body-frame forces, c_x, c_y) in its own standard form,
    # A x <= b, C x = d (reference.load_polytope: the scene's rows and the COM's wrench written out).
    n = len(s.contacts)
    A, b, C, d = reference.load_polytope(s, reference.com_wrench(s, regions.DEFAULT_PLANE), 0.0)
    nv = A.shape[1]
    # Bretl's method as pypoman implements it stops expanding an edge below an absolute cross product
    # of 1e-4 and drops vertices closer than 1e-2 (units of its output): projecting onto COM coordinates
    # in units of 1e-4 m makes those 1e-12 m^2 and 1e-6 m. (pypoman's cdd method, in floating point,
    # reports two spurious rays for this bounded polygon.)
    unit = 1e-4
    E = np.zeros((2, nv))
    E[0, 3 * n], E[1, 3 * n + 1] = 1.0 / unit, 1.0 / unit
    verts = unit * np.asarray(pypoman.project_polytope((E, np.zeros(2)), (A, b), (C, d), method="bretl", max_iter=2000))
    for u in _ref_directions(36):
        hp = float(np.max(verts @ u))
        assert np.max(R.inner @ u) <= hp + SUPPORT_TOL
        assert np.max(R.outer @ u) >= hp - SUPPORT_TOL
    area_p = polygons.area(polygons.hull(verts))
    assert R.area_inner - 1e-6 <= area_p <= R.area_outer + 1e-6


def _edge_clearance(pts):
    """m: the smallest distance from a foot to a segment between two others (three nearly collinear feet: 0)."""
    out = np.inf
    for i, p in enumerate(pts):
        others = [q for j, q in enumerate(pts) if j != i]
        for j, a in enumerate(others):
            for b in others[j + 1 :]:
                t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
                out = min(out, float(np.linalg.norm(a + t * (b - a) - p)))
    return out


@pytest.mark.full
@settings(max_examples=8, deadline=None)
@given(st.lists(st.floats(-0.2, 0.2), min_size=8, max_size=8), st.floats(0.3, 1.0))
def test_flat_ground_region_contains_the_support_polygon(xy, mu):
    """On level ground with floor 0 the static-equilibrium polygon contains the feet's convex hull
    (equal for pure friction; adhesive feet that can pull make it larger)."""
    pts = np.asarray(xy).reshape(4, 2)
    hull = polygons.hull(pts)
    assume(polygons.area(hull) >= 4e-3)  # a sliver stance: its region is a sliver too, and ill-posed
    # Two feet within 1 mm of each other (hypothesis found (0, 0) and (0, 1e-7)), or a foot within
    # 1 mm of the segment between two others (three nearly collinear feet; found in .ci/run:
    # (6e-8, 0), (0, 0.133), (0.125, 0), (0, 0.1875)): the refinement runs out of edges to split
    # with the gap at 0.15-0.2% > tol and reports "max_rounds" (reproduced at d8c9daa); a known
    # limitation, not this law's domain. The clearance covers both (a foot by another is by its segments).
    assume(_edge_clearance(pts) >= 1e-3)
    cs = tuple(sc.contact(gj.Coulomb(mu=mu), np.array([x, y, -0.05])) for x, y in pts)
    s = _np(sc.Scene(cs, np.array([0.0, 0.0, -1.0]), 0.5))
    box = np.array([-0.5, 0.5, -0.5, 0.5])
    R = regions.region(s, box=box, floor=0.0, tol=1e-3)
    assert R.status == "ok"
    for u in _ref_directions(24):
        assert np.max(R.outer @ u) >= np.max(hull @ u) - SUPPORT_TOL
    # friction only: no COM outside the hull balances, so the inner polygon lies inside it too
    for u in _ref_directions(24):
        assert np.max(R.inner @ u) <= np.max(hull @ u) + SUPPORT_TOL


def test_wall_region_is_a_band_clipped_by_the_box():
    s = stickybot_scene(90.0)
    R = regions.region(s, floor=0.1)
    assert R.status == "ok" and R.any_clipped
    up = np.array([0.0, 1.0])
    # along gravity the COM may move freely: the region reaches the box in +-y
    k = np.argmin(np.linalg.norm(R.directions - up, axis=1))
    assert R.clipped[k] and abs(R.support_lower[k] - R.box[3]) <= 1e-9


def test_bad_input_is_named_before_any_solve():
    s = stickybot_scene(90.0)
    with pytest.raises(ValueError, match="orthogonal"):
        regions.region(s, plane=[[1, 0, 0], [1, 0, 0]])
    with pytest.raises(ValueError, match="unit length"):
        regions.region(s, plane=[[2, 0, 0], [0, 1, 0]])
    with pytest.raises(ValueError, match="u_min < u_max"):
        regions.region(s, box=[0.1, 0.1, -1, 1])
    with pytest.raises(ValueError, match="floor must be >= 0"):
        regions.region(s, floor=-0.1)
    with pytest.raises(ValueError, match="nonzero length"):
        capacity.capacity(s, "force", direction=[0, 0, 0], point=[0, 0, 0])
    with pytest.raises(ValueError, match="finite"):
        capacity.capacity(s, "payload", point=[np.nan, 0, 0])
    with pytest.raises(ValueError, match="kind must be one of"):
        capacity.capacity(s, "torque", point=[0, 0, 0])
    with pytest.raises(ValueError, match="needs direction"):
        capacity.capacity(s, "acceleration")
    with pytest.raises(ValueError, match="nonzero length"):
        regions.support(s, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="unbatched"):
        regions.support(stickybot_scene(np.array([90.0, 100.0])), np.eye(2))
    with pytest.raises(ValueError, match="tol must lie in"):
        regions.region(s, tol=0.0)


@pytest.mark.full
def test_batched_regions_equal_one_by_one(overhang):
    """A batch of scenes refines together (one solve per round); each region equals its own solve."""
    s, R = overhang
    batch = stickybot_scene(np.array([135.0, 180.0]), 0.0, np.array([90.0, 180.0]))
    Rs = regions.region(batch, floor=0.1)
    assert len(Rs) == 2
    for i, Ri in enumerate(Rs):
        one = regions.region(_np(sc.take(sc.broadcast_flat(batch, (2,)), i)), floor=0.1)
        assert Ri.status == one.status == "ok"
        # 1e-9 m: each vertex is an exact LP solution to ~1e-9; the batch only changes its rounding
        # (one vertex measured 1e-12 apart), provided the rounds pick the same directions.
        assert Ri.inner.shape == one.inner.shape
        np.testing.assert_allclose(Ri.inner, one.inner, atol=1e-9)
        np.testing.assert_allclose(Ri.area_outer, one.area_outer, rtol=1e-9)
    np.testing.assert_allclose(Rs[0].area_inner, R.area_inner, rtol=1e-9)


@pytest.mark.full
def test_region_experiments_write_documented_files(tmp_path):
    """region, capacity and design_region end to end (small): the documented fields of region.json and
    capacity.json re-checked from the files alone (scene_from_dict, HiGHS), and each summary's claims."""
    import json

    from gecko_sweeps.run import run_experiment

    small = ["solver.progress=false", f"out_dir={tmp_path}"]
    cfg = compose_config(
        [
            "experiment=region",
            "experiment.region.inclines_deg=[90,135]",
            "experiment.region.other_robots=[]",
            "experiment.region.highs_directions=8",
            *small,
        ]
    )
    s = run_experiment(cfg, str(tmp_path / "region"))
    assert s["all_ok"] and s["grid_agrees"] and s["max_highs_miss_m"] <= SUPPORT_TOL
    data = json.loads((tmp_path / "region.json").read_text())
    assert [c["name"] for c in data["cases"]] == ["stickybot_90", "stickybot_135", "corner_120"]
    for case in data["cases"]:
        one = sc.scene_from_dict(case["scene"])
        P, box = np.asarray(case["plane"]), np.asarray(case["box"])
        inner, outer = np.asarray(case["inner"]), np.asarray(case["outer"])
        assert P.shape == (2, 3) and box.shape == (4,) and inner.shape[1] == 2 == outer.shape[1]
        assert abs(polygons.area(inner) - case["area_inner"]) <= 1e-12
        # counter-clockwise
        assert np.sum(inner[:, 0] * np.roll(inner[:, 1], -1) - np.roll(inner[:, 0], -1) * inner[:, 1]) > 0
        for u in _ref_directions(6):
            h = reference.lp_support(_np(one), u, P, box, case["floor"]).value
            assert np.max(inner @ u) <= h + SUPPORT_TOL and np.max(outer @ u) >= h - SUPPORT_TOL
    assert data["cases"][0]["clipped_by_box"] and not data["cases"][1]["clipped_by_box"]
    assert (tmp_path / "region.png").stat().st_size > 10_000

    cfg = compose_config(
        [
            "experiment=capacity",
            "experiment.capacity.tool_angles.step=45",
            "experiment.capacity.inclines.step=45",
            "experiment.capacity.highs_checks=3",
            *small,
        ]
    )
    s = run_experiment(cfg, str(tmp_path / "capacity"))
    assert s["flagged_points"] == 0 and s["highs_checked"] >= 8 and s["max_highs_difference"] <= 1e-6
    data = json.loads((tmp_path / "capacity.json").read_text())
    kinds = {c["kind"] for c in data["cases"]}
    assert kinds == {"force", "payload", "acceleration"}
    for case in data["cases"][::3]:
        one = _np(sc.scene_from_dict(case["scene"]))
        kw = dict(point=case["point"]) if case["kind"] == "payload" else dict(direction=case["direction"])
        if case["kind"] == "force":
            kw["point"] = case["point"]
        ref = reference.lp_capacity(
            one, case["kind"], floor=case["floor"], cap=capacity.default_cap(one, case["kind"]), **kw
        )
        if case["value"] is None:
            assert ref.value >= capacity.default_cap(one, case["kind"]) - 1e-6
        else:
            assert abs(case["value"] - ref.value) <= 1e-6
            assert case["limiting"]["contact_name"] == one.contacts[case["limiting"]["contact"]].name

    cfg = compose_config(["experiment=design_region", "experiment.design_region.steps=8", *small])
    s = run_experiment(cfg, str(tmp_path / "design_region"))
    assert s["feasible"] and s["max_highs_miss_m"] <= SUPPORT_TOL
    # the optimizer keeps its best iterate: never worse than StickyBot by more than the polygons' gap
    assert s["optimized_area_m2"][1] >= s["stickybot_area_m2"][0]
    data = json.loads((tmp_path / "design_region.json").read_text())
    for key in ("stickybot", "optimized"):
        one = _np(sc.scene_from_dict(data[key]["scene"]))
        inner, outer = np.asarray(data[key]["inner"]), np.asarray(data[key]["outer"])
        for u in _ref_directions(4):
            h = reference.lp_support(one, u, data["plane"], data["box"], data["floor"]).value
            assert np.max(inner @ u) <= h + SUPPORT_TOL and np.max(outer @ u) >= h - SUPPORT_TOL


@pytest.mark.full
def test_region_area_gradient_wrt_angles_alpha_and_mass():
    """d area / d (rear angle, alpha*, mass) through the whole robot-to-scene path, against central
    differences (step 1e-5 deg / kg; 1e-4 relative: the area of 16 fixed directions is piecewise
    smooth, the step stays within one set of active rows)."""
    a = 2 * np.pi * (np.arange(16) + 0.29) / 16
    dirs = np.stack([np.cos(a), np.sin(a)], 1)
    box = regions.default_box(stickybot_scene(135.0))

    def area(rear, alpha, mass):
        rb = gj.stickybot()
        rb = gj.Robot(rb.foot_positions, mass, rb.tail_position)
        foot = gj.DirectionalAdhesion(1.0, alpha, 3.0)
        ang = jnp.stack([jnp.asarray(-30.0), jnp.asarray(30.0), rear, -rear])
        s = sc.from_robot(rb, foot, 135.0, ang)
        return regions.region_area(s, dirs, box=box, floor=0.1)

    x0 = (jnp.asarray(-105.0), jnp.asarray(25.0), jnp.asarray(0.45))
    g = jax.grad(area, argnums=(0, 1, 2))(*x0)
    h = 1e-5
    for i in range(3):
        up = list(x0)
        dn = list(x0)
        up[i], dn[i] = x0[i] + h, x0[i] - h
        fd = (area(*up) - area(*dn)) / (2 * h)
        np.testing.assert_allclose(float(g[i]), float(fd), rtol=1e-4, atol=1e-9)
