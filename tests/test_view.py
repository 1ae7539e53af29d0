"""The 3D view (``gecko_jax.workflows.view``) and ``gecko-view``.

References and tolerances:

* a contact's limit polytope: pypoman's vertex enumeration (cdd, exact arithmetic on the same
  clipped rows): the same vertex set within 1e-9 N (Qhull's intersections are exact to a few
  ulps of the 20 N clip); every vertex satisfies every row within 1e-9 N, and every row is a
  face (three non-collinear vertices on it) or redundant (HiGHS: the other rows imply it);
* the force arrows: the solution's body-frame forces (``SceneSolution.forces_body``) at the
  drawing's scale, 1e-12 m (the same numbers, one product apart); the binding row's distance:
  HiGHS' exact margin (``reference.lp_scene``), 1e-6 N (the exact mode's certified tolerance
  1e-7 N plus rounding);
* the case loader: ``scene.scene_from_dict`` on the file's own fields (identical arrays); a
  climbing step's sample: the step's own forces balance the rebuilt scene's load (gravity and
  ``-m a``) within 1e-6 N and 1e-6 N m, the step solver's equilibrium tolerance;
* the sliders: ``scene.from_robot`` at the new incline, alpha* or F_max (identical rows and
  gravity to 1e-12);
* the page in a real browser (Debian's chromium through Playwright): a canvas whose pixels are
  not one color (variance > 10 in 0-255 units; an empty canvas has 0), and a slider moved by
  its keyboard control that prints the margin ``gecko_jax.solve_scene`` gives at the new value,
  to the 6 decimals the page prints.
"""

import json
import os
import socket
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
from scipy.optimize import linprog

import gecko_jax as gj
from gecko_jax.model import scene as sc
from gecko_jax.solve import reference
from gecko_jax.workflows import view as v
from gecko_jax.workflows.view import _geometry, _params

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIGURES = os.path.join(ROOT, "figures")
CHROMIUM = v.chromium_path()


def _np(scene):
    return jax.tree_util.tree_map(lambda x: np.asarray(x, float), scene)


def _stickybot(incline=90.0, alpha=25.0, f_max=3.0, lateral=True):
    return sc.from_robot(
        gj.stickybot(),
        gj.DirectionalAdhesion(1.0, alpha, f_max, fn_max=3.0),
        incline,
        [0.0, 0.0, 180.0, 180.0],
        lateral_internal=lateral,
    )


# ----------------------------------------------------------------------------
# Polytopes.


@pytest.mark.parametrize(
    "limit",
    [
        gj.DirectionalAdhesion(1.0, 25.0, 3.0, fn_max=3.0),
        gj.DirectionalAdhesion(0.6, 10.0, 1.5),
        gj.Microspine(15.0, 20.0, 3.0, fn_max=3.0),
        gj.Coulomb(0.5, fn_max=4.0),
    ],
    ids=["adhesion_capped", "adhesion", "microspine", "coulomb"],
)
def test_polytope_against_pypoman_every_row_a_face(limit):
    from pypoman import compute_polytope_vertices

    A, p = (np.asarray(x, float) for x in limit.rows(xp=np))
    clip = 20.0
    poly = v.contact_polytope(A, p, clip=clip)
    V = poly.vertices
    assert np.all(A @ V.T - p[:, None] >= -1e-9)
    assert np.all(np.abs(V) <= clip + 1e-9)
    ref = np.array(compute_polytope_vertices(np.vstack([-A, np.eye(3), -np.eye(3)]), np.r_[-p, np.full(6, clip)]))
    assert len(ref) == len(V)
    assert max(np.min(np.max(np.abs(V - r), axis=1)) for r in ref) < 1e-9
    faces = 0
    for i, (a, b) in enumerate(zip(A, p, strict=True)):
        on = V[np.abs(V @ a - b) < 1e-9]
        if len(on) >= 3 and np.linalg.matrix_rank(on[1:] - on[0], tol=1e-9) == 2:
            faces += 1
            assert np.any(poly.face_rows == i), f"no triangle is labeled row {i}"
        else:
            # Not a face: then the row is redundant (HiGHS: the others and the clip already keep
            # a_i . f >= p_i), never a face the enumeration lost.
            others = np.delete(np.arange(len(A)), i)
            res = linprog(a, A_ub=-A[others], b_ub=-p[others], bounds=[(-clip, clip)] * 3, method="highs")
            assert res.status == 0 and res.fun >= b - 1e-9, f"row {i} is not redundant yet not a face"
    assert faces >= 3
    # Every triangle labeled with a row lies on it.
    for tri, r in zip(poly.faces, poly.face_rows, strict=True):
        if r >= 0:
            assert np.allclose(V[tri] @ A[r], p[r], atol=1e-9)


def test_polytope_of_a_reduced_basis():
    """The tail (q = 1) is the segment [0, clip] along N; a fore-aft foot (q = 2) a polygon in its plane."""
    A, p = gj.Unilateral().rows(xp=np)
    seg = v.contact_polytope(A, p, gj.Unilateral().force_basis(), clip=5.0)
    assert np.allclose(sorted(seg.vertices[:, 2]), [0.0, 5.0]) and np.allclose(seg.vertices[:, :2], 0.0)
    scene = _np(_stickybot(lateral=False))
    c = scene.contacts[0]
    B = _geometry.contact_basis(c)
    poly = v.contact_polytope(c.A, c.p, B, clip=5.0)
    n = np.cross(B[:, 0], B[:, 1])
    assert np.allclose(poly.vertices @ n, 0.0, atol=1e-12)  # in the plane the basis spans
    assert np.all(np.asarray(c.A) @ poly.vertices.T - np.asarray(c.p)[:, None] >= -1e-9)
    with pytest.raises(ValueError, match="clip"):
        v.contact_polytope(c.A, c.p, B, clip=0.0)
    with pytest.raises(ValueError, match="satisfies"):
        v.contact_polytope(np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]), np.array([-1.0, 2.0]), clip=5.0)


# ----------------------------------------------------------------------------
# The drawing of a solution.


@pytest.mark.parametrize("incline", [60.0, 110.0])
def test_arrows_are_the_solution_forces_and_the_binding_row_is_highs_margin(incline):
    scene = _stickybot(incline)
    sol = gj.solve_scene(scene, settings=gj.BarrierSettings.exact())
    one = _np(scene)
    d = v.draw(one, np.asarray(sol.forces))
    fb = np.asarray(sol.forces_body)
    for j, c in enumerate(one.contacts):
        (a,) = [x for x in d.arrows if x.name == f"forces/{c.name}"]
        assert np.allclose(a.start, c.position, atol=1e-12)
        assert np.allclose((a.end - a.start) / d.scale, fb[j], atol=1e-10)
    (g,) = [x for x in d.arrows if x.name == "gravity"]
    assert np.allclose((g.end - g.start) / d.scale, 0.45 * 9.81 * np.asarray(one.gravity), atol=1e-10)
    exact = reference.lp_scene(one).margin
    assert abs(d.binding.distance - exact) < 1e-6
    # The binding row is the least of every margin row's distance, and its face is highlighted.
    every = [
        float(_geometry.row_distances(c.A, c.p, np.asarray(sol.forces)[j])[i])
        for j, c in enumerate(one.contacts)
        for i in range(c.n_rows)
        if c.margin_rows[i]
    ]
    assert d.binding.distance == min(every)
    if d.binding.name == "tail":  # a segment (q = 1): drawn in the binding color
        (seg,) = [x for x in d.lines if x.name == "limits/tail"]
        assert seg.color == _geometry.COLORS["binding_contact"]
    else:
        (face,) = [m for m in d.meshes if m.name.endswith("binding_row")]
        A, p = np.asarray(one.contacts[d.binding.contact].A), np.asarray(one.contacts[d.binding.contact].p)
        R, x = (
            np.asarray(one.contacts[d.binding.contact].rotation),
            np.asarray(one.contacts[d.binding.contact].position),
        )
        f = (face.vertices[np.unique(face.faces)] - x) @ R / d.scale  # its corners in the contact frame, N
        assert np.allclose(f @ A[d.binding.row], p[d.binding.row], atol=1e-9)
    W = d.world_from_body
    assert np.allclose(W @ np.asarray(one.gravity), [0.0, 0.0, -1.0], atol=1e-12)
    assert np.allclose(W @ W.T, np.eye(3), atol=1e-12) and np.linalg.det(W) > 0


@pytest.mark.parametrize("g", [(0.0, 0.0, -1.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0), (0.6, 0.0, 0.8)])
def test_world_rotation_puts_gravity_down(g):
    W = v.world_from_body(g)
    assert np.allclose(W @ np.asarray(g) / np.linalg.norm(g), [0, 0, -1], atol=1e-12)
    assert np.allclose(W.T @ W, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(W), 1.0)


def test_surfaces_inferred_from_the_contacts():
    cases = {c.name: c for c in v.load_cases(os.path.join(FIGURES, "terrain.json"))}
    pole = [c for n, c in cases.items() if n.startswith("pole_r_")]
    assert pole
    for c in pole:
        X = np.array([np.asarray(k.position) for k in c.scene.contacts])
        N = np.array([np.asarray(k.rotation)[:, 2] for k in c.scene.contacts])
        feet = [i for i, k in enumerate(c.scene.contacts) if k.name != "tail"]
        fit = _geometry.fit_cylinder(X[feet], N[feet])
        assert fit is not None
        radius = float(c.name.rsplit("_", 1)[1])  # the case's pole radius, m
        assert abs(fit[2] - radius) < 1e-9, c.name
    flat = _np(_stickybot(90.0))
    (plane,) = [m for m in _geometry.surfaces(flat) if "plane" in m.name]
    assert np.allclose(plane.vertices[:, 2], -0.02)  # the feet's and the tail's plane
    corner = cases["corner_directional_adhesion_90"]
    planes = [m for m in _geometry.surfaces(corner.scene) if "plane" in m.name]
    assert len(planes) == 2
    normals = [np.cross(m.vertices[1] - m.vertices[0], m.vertices[2] - m.vertices[0]) for m in planes]
    cosine = abs(normals[0] @ normals[1]) / np.linalg.norm(normals[0]) / np.linalg.norm(normals[1])
    assert abs(cosine) < 1e-9  # a 90 deg corner: two walls at right angles


# ----------------------------------------------------------------------------
# Data files.


def _fields(case):
    return case["scene"] if "scene" in case else case


@pytest.mark.parametrize("name", ["terrain", "region", "capacity", "actuation", "risk", "contingency"])
def test_case_loader_rebuilds_the_files_scenes(name):
    path = os.path.join(FIGURES, f"{name}.json")
    data = json.load(open(path))
    cases = v.load_cases(path)
    with_scene = [c for c in data["cases"] if "scene" in c or "contacts" in c]
    assert len(cases) == len(with_scene)
    for got, raw in zip(cases, with_scene, strict=True):
        assert got.name == raw["name"]
        want = sc.scene_from_dict(_fields(raw))
        assert got.scene.structure() == want.structure()
        for a, b in zip(jax.tree_util.tree_leaves(got.scene), jax.tree_util.tree_leaves(want), strict=True):
            assert np.array_equal(np.asarray(a), np.asarray(b))
        if "force" in _fields(raw)["contacts"][0]:
            assert np.array_equal(got.forces, [k["force"] for k in _fields(raw)["contacts"]])
        if name == "region":
            assert np.array_equal(got.region[1], raw["inner"])
        if name == "capacity" and raw["kind"] == "force":
            assert got.load[2] == raw["value"]


def test_step_samples_balance_their_rebuilt_scenes():
    """fig11.json: each sample's forces (the step solver's) balance the rebuilt scene's load."""
    data = json.load(open(os.path.join(FIGURES, "fig11.json")))
    cases = v.load_cases(os.path.join(FIGURES, "fig11.json"))
    assert len(cases) == len(data["samples"])
    assert len({c.series for c in cases}) == 4
    for c, s in zip(cases, data["samples"], strict=True):
        if not s["converged"]:
            continue
        one = c.scene
        fb = np.array([np.asarray(k.rotation) @ f for k, f in zip(one.contacts, c.forces, strict=True)])
        X = np.array([np.asarray(k.position) for k in one.contacts])
        # The contacts supply m (a - G g): the scene's gravity and its inertial wrench, from its fields.
        want = s["mass"] * (
            np.asarray(s["com_accel"]) - 9.81 * np.asarray(sc.gravity_from_incline(np.deg2rad(s["incline_deg"])))
        )
        grav = -float(one.mass) * float(one.gravity_magnitude) * np.asarray(one.gravity)
        load = np.concatenate([grav, np.zeros(3)]) + np.asarray(one.inertial)
        assert np.allclose(load[:3], want, atol=1e-12) and np.allclose(load[3:], 0.0)
        assert np.max(np.abs(fb.sum(0) - load[:3])) < 1e-6
        assert np.max(np.abs(np.cross(X, fb).sum(0))) < 1e-6
        assert c.t == s["t"] and c.answer["margin"] == s["margin"]


def test_bad_files_and_cases_are_named(tmp_path):
    summary = os.path.join(FIGURES, "summary.json")
    with pytest.raises(v.ViewError, match="holds no scenes"):
        v.load_cases(summary)
    with pytest.raises(v.ViewError, match="no such file"):
        v.load_cases(str(tmp_path / "nope.json"))
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(v.ViewError, match="not a JSON"):
        v.load_cases(str(tmp_path / "bad.json"))
    cases = v.load_cases(os.path.join(FIGURES, "region.json"))
    with pytest.raises(v.ViewError, match=r"no case 'nope'; the known cases: .*stickybot_0"):
        v.pick(cases, "nope")
    raw = json.load(open(os.path.join(FIGURES, "region.json")))
    case = raw["cases"][0]
    del case["scene"]["contacts"][1]["rows"]
    with pytest.raises(
        v.ViewError, match=r"case 'stickybot_0'.*contacts\[1\] \('foot2'\): the field 'rows' is missing"
    ):
        v.cases_of({"cases": [case]}, "f.json")
    case = raw["cases"][1]
    case["scene"]["contacts"] = "x"
    with pytest.raises(v.ViewError, match=r"case '.*'\.contacts: must be a non-empty list"):
        v.cases_of({"cases": [case]}, "f.json")
    case = raw["cases"][2]
    case["scene"]["contacts"][0]["position"] = [0.0, "a", 0.0]
    with pytest.raises(v.ViewError, match=r"contacts\[0\] \('foot1'\)\.position: must be numbers of shape \(3,\)"):
        v.cases_of({"cases": [case]}, "f.json")
    case = raw["cases"][3]
    case["scene"]["mass"] = [1.0, 2.0]
    with pytest.raises(v.ViewError, match=r"\.mass: must have shape \(\)"):
        v.cases_of({"cases": [case]}, "f.json")


def test_port_in_use_is_named():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(v.ViewError, match=f"port {port} on 127.0.0.1 is in use"):
            v.check_port("127.0.0.1", port)
    with pytest.raises(v.ViewError, match="0..65535"):
        v.check_port("127.0.0.1", 70000)
    assert v.check_port("127.0.0.1", 0) > 0


# ----------------------------------------------------------------------------
# Sliders.


def test_sliders_give_the_scene_from_robot_builds():
    base = _np(_stickybot(90.0))
    pars = {p.name: p for p in _params.defaults(base)}
    assert set(pars) == {"incline", "turn feet", "COM x", "COM y", "alpha*", "F_max"}
    assert pars["incline"].initial == pytest.approx(90.0, abs=1e-9)
    assert pars["alpha*"].initial == pytest.approx(25.0, abs=1e-9) and pars["F_max"].initial == 3.0
    for name, value, want in [
        ("incline", 125.0, _stickybot(125.0)),
        ("alpha*", 12.0, _stickybot(90.0, alpha=12.0)),
        ("F_max", 1.7, _stickybot(90.0, f_max=1.7)),
    ]:
        got = pars[name].apply(base, value)
        for a, b in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(_np(want)), strict=True):
            assert np.allclose(a, b, atol=1e-12), name
    moved = pars["COM y"].apply(base, 0.03)
    for a, b in zip(moved.contacts, base.contacts, strict=True):
        assert np.allclose(a.position, b.position - [0.0, 0.03, 0.0])
    turned = pars["turn feet"].apply(base, 180.0)
    assert np.allclose(turned.contacts[0].rotation, _np(_stickybot(90.0)).contacts[2].rotation, atol=1e-12)
    assert np.array_equal(turned.contacts[4].rotation, base.contacts[4].rotation)  # the tail stays
    leaf = _params.leaf(base, "foot1.p[3]=-6:-1")
    assert (leaf.initial, leaf.lo, leaf.hi) == (-3.0, -6.0, -1.0)
    assert leaf.apply(base, -2.0).contacts[0].p[3] == -2.0
    assert float(_params.leaf(base, "mass").apply(base, 0.9).mass) == 0.9


@pytest.mark.parametrize(
    "spec, match",
    [
        ("nose.p[0]", "no contact 'nose'"),
        ("foot1.rotation[0]", "FIELD position, p or A"),
        ("foot1.p[9]", r"index \[9\] is outside"),
        ("foot1.A[0]", r"shape \(5, 3\)"),
        ("mass=0:2", "must stay > 0"),
        ("foot1.p[0]=3:1", "finite lo < hi"),
        ("foot1.p[0]=a:b", "two numbers"),
    ],
)
def test_bad_parameters_are_named(spec, match):
    with pytest.raises(v.ViewError, match=match):
        _params.leaf(_np(_stickybot()), spec)


def test_snapshot_is_a_picture(tmp_path):
    from PIL import Image

    out = v.snapshot(os.path.join(FIGURES, "terrain.json"), str(tmp_path / "pole.png"), case="pole_r_microspine_0.02")
    img = np.asarray(Image.open(out).convert("L"), float)
    assert img.shape[0] > 400 and img.var() > 100.0


def test_viewer_re_solves_and_refines_the_region_for_a_moved_slider():
    """The server's own API (no browser): a slider moved gives solve_scene's margin at the new value,
    and the refined region is gecko_jax.region's for the moved scene, not the file's."""
    path = os.path.join(FIGURES, "region.json")
    raw = {c["name"]: c for c in json.load(open(path))["cases"]}
    name = next(n for n, c in raw.items() if abs(c["incline_deg"] - 90.0) < 1e-9)
    with v.view(path, case=name, port=0, block=False) as viewer:
        assert viewer.values()["incline"] == pytest.approx(90.0, abs=1e-9)
        assert "region" not in " ".join(viewer.text)  # the file's region, drawn as it is
        viewer.set("incline", 100.0)
        moved = sc.scene_from_dict(raw[name]["scene"]).replace(gravity=sc.gravity_from_incline(np.deg2rad(100.0)))
        want = float(gj.solve_scene(moved).margin)
        assert viewer.text[0] == f"margin: {want:.6f} N"
        assert any("refine it again" in t for t in viewer.text)
        viewer.refine_region()
        ref = gj.region(moved, plane=raw[name]["plane"], box=raw[name]["box"], floor=raw[name]["floor"])
        assert any(t.startswith("region refined now") for t in viewer.text)
        assert np.allclose(viewer._region_now[2], ref.inner, atol=1e-12)
        viewer.set("incline", 90.0)  # back at the file's parameters: the file's region again
        assert not any("region" in t for t in viewer.text)


# ----------------------------------------------------------------------------
# The served page, in a real browser.


def _browser():
    if CHROMIUM is None:
        if os.environ.get("GECKO_REQUIRE_BROWSER"):
            pytest.fail("no chromium on the PATH (.ci/run installs Debian's chromium)")
        pytest.skip("no chromium on the PATH: apt-get install chromium (or set GECKO_CHROMIUM)")
    from playwright.sync_api import sync_playwright

    return sync_playwright()


@pytest.mark.full
def test_page_in_a_real_browser_draws_and_re_solves():
    scene = _stickybot(90.0)
    viewer = v.view(scene, port=0, block=False)
    try:
        with _browser() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=list(v.CHROMIUM_ARGS))
            page = browser.new_page(viewport={"width": 1100, "height": 760})
            page.goto(viewer.url)
            page.wait_for_selector("canvas", timeout=60_000)
            page.get_by_text("margin:").first.wait_for(timeout=60_000)
            # The scene arrives over the websocket after the page: wait until it is drawn.
            deadline, var = time.time() + 60, 0.0
            while time.time() < deadline and var <= 10.0:
                time.sleep(1.0)
                from io import BytesIO

                from PIL import Image

                png = page.locator("canvas").first.screenshot()
                var = float(np.asarray(Image.open(BytesIO(png)).convert("L"), float).var())
            assert var > 10.0, "the 3D canvas stayed blank"
            # The incline slider (the first) moved by its keyboard control, as a user would.
            thumb = page.locator("[role=slider]").first
            thumb.focus()
            for _ in range(5):
                page.keyboard.press("ArrowRight")
            want = float(gj.solve_scene(_stickybot(95.0)).margin)
            text = f"margin: {want:.6f} N"
            page.get_by_text(text).first.wait_for(timeout=60_000)
            assert viewer.values()["incline"] == 95.0
            browser.close()
    finally:
        viewer.close()


@pytest.mark.full
def test_cli_serves_prints_its_url_and_names_bad_input(tmp_path):
    import urllib.request

    env = dict(os.environ)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gecko_sweeps.view",
            os.path.join(FIGURES, "terrain.json"),
            "--case",
            "pole_r_microspine_0.02",
            "--port",
            "0",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    try:
        url = None
        deadline = time.time() + 120
        while time.time() < deadline and url is None:
            line = proc.stdout.readline()
            if "gecko-view: serving" in line:
                url = line.split(" at ")[1].split()[0]
        assert url and url.startswith("http://127.0.0.1:")
        assert b"<html" in urllib.request.urlopen(url, timeout=30).read().lower()
        assert proc.poll() is None  # still serving
    finally:
        proc.terminate()
        proc.wait(30)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        run = subprocess.run(
            [sys.executable, "-m", "gecko_sweeps.view", "--port", str(port)],
            capture_output=True,
            text=True,
            timeout=300,
        )
    assert run.returncode == 2 and f"port {port} on 127.0.0.1 is in use" in run.stderr and "Traceback" not in run.stderr
    run = subprocess.run(
        [sys.executable, "-m", "gecko_sweeps.view", os.path.join(FIGURES, "terrain.json"), "--case", "nope"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 2 and "no case 'nope'; the known cases: corner_" in run.stderr
    out = tmp_path / "c.png"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "gecko_sweeps.view",
            "experiment=corner",
            "experiment.terrain.corner_deg.step=60",
            "--png",
            str(out),
            "--case",
            "corner_directional_adhesion_120",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert out.stat().st_size > 10_000


def test_motion_paths_open_as_series_with_their_wrench():
    """motion.json's path points: each a series member whose scene carries the wrench of its body state;
    its exact margin is the point's (HiGHS, 1e-6 N)."""
    data = json.load(open(os.path.join(FIGURES, "motion.json")))
    cases = v.load_cases(os.path.join(FIGURES, "motion.json"))
    path = next(c for c in data["cases"] if c["name"] == "transition_floor_to_wall")
    series = [c for c in cases if c.series == path["name"]]
    assert len(series) == len(path["points"]) and [c.t for c in series] == path["s"]
    for c, pt in list(zip(series, path["points"], strict=True))[::4]:
        assert abs(reference.lp_scene(_np(c.scene)).margin - pt["margin"]) < 1e-6
