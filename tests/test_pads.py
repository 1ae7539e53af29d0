"""Pads (``gecko_jax.model.pads``): area contacts of tiles with a load model.

References and tolerances:

* the contact wrench cone: Caron, Pham and Nakamura (ICRA 2015, arXiv 1501.04719), the 16
  inequalities for a rectangle with Coulomb pyramids ``|f_x|, |f_y| <= mu f_z`` at its corners
  (pymanoid's ``Contact.wrench_inequalities`` writes the same 16), typed here from the paper.
  Our ``free`` pad of four Coulomb corner tiles (4 facets: the pyramid ``mu / sqrt(2)``) against
  them on the section ``f_z <= 1`` (the cone is unbounded): support functions in 200 random
  directions by HiGHS on both sides, 1e-9 (both are small exact LPs); every generator of ours
  satisfies the 16 to 1e-12; every vertex of Caron's section (pypoman's cdd enumeration) is a
  wrench our tiles realize (HiGHS feasibility, 1e-9);
* ``free``: HiGHS (``reference.lp_scene``) on the scene with every tile a point contact built
  by ``scene.contact`` (not through the pad): 1e-6 N (the exact mode's certified tolerance);
* ``elastic``: the closed forms of a rigid plate on a Winkler foundation (equal tile forces under
  a pull at the centroid; ``f_t = F/n + M y_t / sum y^2`` under a moment about L), 1e-9
  relative; its LP against HiGHS written here over the backing's displacement (6 unknowns a
  pad, ``f_t = K_t (delta + theta x r_t)``), not over the wrench the library uses: 1e-6 N;
* ``shared``: equal tile forces summing to the pad's force (1e-12 relative), and its LP against
  HiGHS written here over one force a pad: 1e-6 N;
* gradients (pad size, one tile's stiffness, the pad's position and turn) against central
  finite differences of the smoothed margin, step 1e-6 of the parameter's scale: 2e-5
  relative (the smoothed margin is smooth; its solve stops at a Newton decrement of ~1e-9 N);
* one compilation per pad structure: a second pad of the same structure (other positions,
  stiffness, rows) traces no new program (jax's trace events).
"""

import contextlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import linprog

import gecko_jax as gj
from gecko_jax.model import pads, statics
from gecko_jax.model import scene as sc
from gecko_jax.solve import reference

EXACT = gj.BarrierSettings.exact()
ADH = gj.DirectionalAdhesion(mu=1.0, alpha_deg=25.0, f_max=3.0 / 9)
CORNERS = [(0.1, 0.1), (-0.1, 0.1), (0.1, -0.1), (-0.1, -0.1)]


def _four_pads(load_model, rng=None, stiffness=(1e4, 1e4), turn=0.0, tilt=False):
    """Four pads at the corners; ``rng``: random stiffness and tile turns; ``tilt``: each pad on its own
    plane (normal up to ~20 deg off Z), so that a pad's frame is not the body's."""
    out = []
    for i, (x, y) in enumerate(CORNERS):
        k = stiffness if rng is None else rng.uniform(0.5, 2.0, (6, 2)) * 1e4
        angle = turn if rng is None else rng.uniform(-0.6, 0.6)
        R = None
        if tilt:
            assert rng is not None
            normal = np.array([*rng.uniform(-0.35, 0.35, 2), 1.0])
            R = np.asarray(sc.frame_from_normal(normal, np.array([0.0, 1.0, 0.0])))
        out.append(
            pads.tiled_pad(
                ADH,
                (0.03, 0.02),
                (3, 2),
                position=(x, y, 0.0),
                rotation=R,
                load_model=load_model,
                stiffness=k,
                tile_angle_rad=angle,
                name=f"pad{i}",
            )
        )
    return out


def _scene(pad_list, incline_deg=100.0, mass=0.3):
    cs = sum((p.contacts() for p in pad_list), ())
    return sc.Scene(cs, sc.gravity_from_incline(np.deg2rad(incline_deg)), mass)


# ----------------------------------------------------------------------------
# The contact wrench cone (Caron et al. 2015).


def _caron_rows(X, Y, mu):
    """``F w <= 0``: Caron, Pham and Nakamura's 16 faces, ``w = (f, tau)`` at the rectangle's centre."""
    rows = [
        [-1, 0, -mu, 0, 0, 0],
        [1, 0, -mu, 0, 0, 0],
        [0, -1, -mu, 0, 0, 0],
        [0, 1, -mu, 0, 0, 0],
        [0, 0, -Y, -1, 0, 0],
        [0, 0, -Y, 1, 0, 0],
        [0, 0, -X, 0, -1, 0],
        [0, 0, -X, 0, 1, 0],
    ]
    for a in (-1, 1):
        for b in (-1, 1):
            # tau_z <= mu (X + Y) f_z - |Y f_x + mu tau_x| - |X f_y + mu tau_y|
            rows.append([a * Y, b * X, -(X + Y) * mu, a * mu, b * mu, 1])
            # -tau_z <= mu (X + Y) f_z - |Y f_x - mu tau_x| - |X f_y - mu tau_y|
            rows.append([a * Y, b * X, -(X + Y) * mu, -a * mu, -b * mu, -1])
    return np.array(rows, float)


def _corner_pad(X, Y, mu, limit=None):
    """Tiles at the rectangle's corners ``(+-X, +-Y)``: a 2 x 2 grid of cells ``2X x 2Y`` has its
    cell centres there."""
    limit = gj.Coulomb(mu) if limit is None else limit
    return pads.tiled_pad(limit, (4 * X, 4 * Y), (2, 2), load_model="free", name="cwc")


def _tile_lp(pad_list, section=True):
    """Our pad's wrench set in HiGHS' form over the tiles' unknowns: ``W = G u``, rows ``a u >= p``."""
    cs = sum((p.contacts() for p in pad_list), ())
    G = np.concatenate([np.asarray(statics.contact_wrench(c, np)) for c in cs], 1)
    rows = [np.asarray(statics.contact_rows(c)[0]) for c in cs]
    ps = [np.asarray(statics.contact_rows(c)[1]) for c in cs]
    nu = G.shape[1]
    A_ub = np.zeros((sum(len(p) for p in ps), nu))
    off_r = off_u = 0
    for a, p in zip(rows, ps, strict=True):
        A_ub[off_r : off_r + len(p), off_u : off_u + a.shape[1]] = -a
        off_r, off_u = off_r + len(p), off_u + a.shape[1]
    b_ub = -np.concatenate(ps)
    if section:
        A_ub, b_ub = np.vstack([A_ub, G[2][None]]), np.concatenate([b_ub, [1.0]])
    return G, A_ub, b_ub


@pytest.mark.parametrize("X,Y,mu", [(0.05, 0.02, 0.7), (0.01, 0.03, 0.4)])
def test_free_corner_pad_is_carons_wrench_cone(X, Y, mu):
    pad = _corner_pad(X, Y, mu)
    F = _caron_rows(X, Y, mu / np.sqrt(2.0))  # Coulomb(mu, 4 facets) is the pyramid mu / sqrt(2)
    G, A_ub, b_ub = _tile_lp([pad])
    rng = np.random.default_rng(0)
    for c in rng.standard_normal((200, 6)):
        ours = linprog(-(c @ G), A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * G.shape[1], method="highs")
        theirs = linprog(
            -c,
            A_ub=np.vstack([F, np.eye(6)[2]]),
            b_ub=np.concatenate([np.zeros(16), [1.0]]),
            bounds=[(None, None)] * 6,
            method="highs",
        )
        assert ours.status == theirs.status == 0
        assert abs(ours.fun - theirs.fun) <= 1e-9 * (1 + abs(theirs.fun))
    # Ours in theirs: every generator (a corner's pyramid edge at f_z = 1, with its moment).
    for c in pad.contacts():
        Bw = np.asarray(statics.contact_wrench(c, np))
        for e in [(1, 0), (-1, 0), (0, 1), (0, -1)]:
            f = np.array([e[0] * mu / np.sqrt(2), e[1] * mu / np.sqrt(2), 1.0])
            assert np.max(F @ (Bw @ f)) <= 1e-12
    # Theirs in ours: every vertex of the section is a wrench the four tiles realize.
    import pypoman

    verts = pypoman.compute_polytope_vertices(np.vstack([F, np.eye(6)[2]]), np.concatenate([np.zeros(16), [1.0]]))
    assert len(verts) >= 9
    for v in verts:
        res = linprog(
            np.zeros(G.shape[1]),
            A_ub=A_ub[:-1],
            b_ub=b_ub[:-1],
            A_eq=G,
            b_eq=v,
            bounds=[(None, None)] * G.shape[1],
            method="highs",
        )
        assert res.status == 0, v
        assert np.abs(G @ res.x - v).max() <= 1e-9


def test_adhesive_corner_pad_admits_pull_and_is_bounded():
    """With adhesion rows the cone becomes a polytope: it holds a pull (total ``f_z < 0``) and is
    bounded (``F_max``), unlike Caron's cone (``f_z >= 0``, unbounded)."""
    pad = _corner_pad(0.02, 0.01, 1.0, ADH)
    G, A_ub, b_ub = _tile_lp([pad], section=False)
    free = [(None, None)] * G.shape[1]
    pull = linprog(G[2], A_ub=A_ub, b_ub=b_ub, bounds=free, method="highs")  # min f_z
    assert pull.status == 0 and pull.fun < -0.1  # adhesion: a pull of more than 0.1 N
    # Eq. 1's F_max caps each tile's F_T: the pad's shear along T is at most 4 F_max.
    shear = linprog(-G[1], A_ub=A_ub, b_ub=b_ub, bounds=free, method="highs")
    assert shear.status == 0 and abs(-shear.fun - 4 * float(ADH.f_max)) <= 1e-9
    F = _caron_rows(0.02, 0.01, 1.0 / np.sqrt(2))
    assert np.max(F @ (G @ pull.x)) > 0  # the pull lies outside the friction cone


# ----------------------------------------------------------------------------
# The three load models against hand-written LPs and closed forms.


def test_free_pad_equals_its_tiles_as_point_contacts():
    pad_list = _four_pads("free", np.random.default_rng(1))
    s = _scene(pad_list)
    points = []
    for p in pad_list:
        for i in range(p.n_tiles):
            lim = gj.PolyhedralLimit(np.asarray(p.A)[i], np.asarray(p.p)[i])
            points.append(sc.contact(lim, np.asarray(p.tile_positions)[i], np.asarray(p.tile_rotations)[i]))
    ref = reference.lp_scene(sc.Scene(tuple(points), s.gravity, s.mass))
    sol = gj.solve_scene(s, settings=EXACT)
    assert ref.status == 0 and bool(sol.converged)
    assert abs(float(sol.lower) - ref.margin) <= 1e-6


def _pull_scene(pad, force, moment):
    """One pad alone at the COM: its wrench must be ``(force, moment)`` (body frame, about its point)."""
    limit_free = pad.replace(
        A=np.broadcast_to(np.vstack([np.eye(3), -np.eye(3)]), (pad.n_tiles, 6, 3)).copy(),
        p=np.full((pad.n_tiles, 6), -100.0),
        margin_rows=(True,) * 6,
    )
    inertial = np.concatenate([np.asarray(force, float), np.asarray(moment, float)])
    return limit_free, sc.Scene(
        limit_free.contacts(),
        np.array([0.0, 0.0, -1.0]),
        1e-3,
        sc.WRENCH_ROWS,
        9.81,
        inertial - np.array([0, 0, 1e-3 * 9.81, 0, 0, 0]),
    )


def test_elastic_pad_closed_forms_pull_and_moment():
    pad = pads.tiled_pad(ADH, (0.04, 0.03), (4, 3), load_model="elastic", stiffness=(2e4, 5e4))
    y = np.asarray(pad.tile_positions)[:, 1]
    for F, M in [((0.0, 0.0, -2.0), (0.0, 0.0, 0.0)), ((0.0, 0.0, -2.0), (0.03, 0.0, 0.0))]:
        box, s = _pull_scene(pad, F, M)
        sol = gj.solve_scene(s, settings=EXACT)
        assert bool(sol.converged)
        tf = np.asarray(pads.tile_forces(box, sol.forces[0], sol.moments[0]))
        want = F[2] / pad.n_tiles + M[0] * y / np.sum(y * y)
        np.testing.assert_allclose(tf[:, 2], want, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(tf[:, :2], 0.0, atol=1e-12)
        np.testing.assert_allclose(np.sum(tf, 0), F, atol=1e-12)


def _tile_margin_rows(p, t, cols, M, nv, rows, rhs):
    """Tile ``t``'s rows ``d <= (a R_t^T M x - p) / |a|`` over the variables ``x[cols]`` (``M``: body-frame
    tile force per variable), the margin ``d`` last."""
    Rt = np.asarray(p.tile_rotations)[t]
    for a, pp in zip(np.asarray(p.A)[t], np.asarray(p.p)[t], strict=True):
        nrm = np.linalg.norm(a)
        row = np.zeros(nv)
        row[cols] = -(a @ Rt.T @ M) / nrm
        row[-1] = 1.0
        rows.append(row)
        rhs.append(-pp / nrm)


def _load_and_cost(s, nv):
    """Gravity's wrench the contacts balance, and ``max d`` (the last variable) as HiGHS' cost."""
    cost = np.zeros(nv)
    cost[-1] = -1.0
    return np.concatenate([-float(s.mass) * 9.81 * np.asarray(s.gravity), np.zeros(3)]), cost


def _displacement_lp(s, pad_list):
    """HiGHS over each elastic pad's backing displacement ``(delta, theta)``: ``f_t = K_t (delta + theta x r_t)``."""
    nv = 6 * len(pad_list) + 1
    A_eq = np.zeros((6, nv))
    rows, rhs = [], []
    for j, p in enumerate(pad_list):
        x = np.asarray(p.tile_positions)
        r = x - np.asarray(p.position)
        for t in range(p.n_tiles):
            Rt = np.asarray(p.tile_rotations)[t]
            ks, kn = np.asarray(p.stiffness)[t]
            K = Rt @ np.diag([ks, ks, kn]) @ Rt.T
            skew = np.array([[0, -r[t, 2], r[t, 1]], [r[t, 2], 0, -r[t, 0]], [-r[t, 1], r[t, 0], 0]])
            KJ = K @ np.hstack([np.eye(3), -skew])  # body force per displacement
            A_eq[:3, 6 * j : 6 * j + 6] += KJ
            A_eq[3:, 6 * j : 6 * j + 6] += np.cross(x[t], KJ.T).T
            _tile_margin_rows(p, t, slice(6 * j, 6 * j + 6), KJ, nv, rows, rhs)
    b, cost = _load_and_cost(s, nv)
    # Displacements are ~1e-5 m: scale the columns so HiGHS' tolerances see forces.
    scale = np.ones(nv)
    scale[:-1] = 1e-4
    res = linprog(
        cost,
        A_ub=np.array(rows) * scale,
        b_ub=np.array(rhs),
        A_eq=A_eq * scale,
        b_eq=b,
        bounds=[(None, None)] * nv,
        method="highs",
    )
    assert res.status == 0
    return -res.fun


def test_elastic_pads_lp_against_highs_over_displacements():
    pad_list = _four_pads("elastic", np.random.default_rng(2), tilt=True)
    s = _scene(pad_list, incline_deg=100.0)
    sol = gj.solve_scene(s, settings=EXACT)
    assert bool(sol.converged)
    assert abs(float(sol.lower) - _displacement_lp(s, pad_list)) <= 1e-6
    assert abs(float(sol.lower) - reference.lp_scene(s).margin) <= 1e-6


def test_shared_pads_equal_tile_forces_and_lp_against_highs():
    pad_list = _four_pads("shared", np.random.default_rng(3), tilt=True)
    s = _scene(pad_list, incline_deg=120.0)
    sol = gj.solve_scene(s, settings=EXACT)
    assert bool(sol.converged)
    # HiGHS over one body-frame force per pad (every tile's), every tile's rows on it (tiles' own frames).
    nv = 3 * len(pad_list) + 1
    A_eq = np.zeros((6, nv))
    rows, rhs = [], []
    for j, p in enumerate(pad_list):
        x = np.asarray(p.tile_positions)
        A_eq[:3, 3 * j : 3 * j + 3] = p.n_tiles * np.eye(3)
        A_eq[3:, 3 * j : 3 * j + 3] = sum(np.cross(xt, np.eye(3)).T for xt in x)  # sum of [x_t]x
        for t in range(p.n_tiles):
            _tile_margin_rows(p, t, slice(3 * j, 3 * j + 3), np.eye(3), nv, rows, rhs)
    b, cost = _load_and_cost(s, nv)
    res = linprog(
        cost, A_ub=np.array(rows), b_ub=np.array(rhs), A_eq=A_eq, b_eq=b, bounds=[(None, None)] * nv, method="highs"
    )
    assert res.status == 0 and abs(float(sol.lower) + res.fun) <= 1e-6
    for j, p in enumerate(pad_list):
        tf = np.asarray(pads.tile_forces(p, sol.forces[j], sol.moments[j]))  # tile frames
        body = np.einsum("tij,tj->ti", np.asarray(p.tile_rotations), tf)
        np.testing.assert_allclose(body, np.broadcast_to(body[0], body.shape), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(body.sum(0), np.asarray(sol.forces_body[j]), rtol=1e-12, atol=1e-14)


def test_load_models_order_free_elastic_shared():
    """The feasible sets nest (free contains elastic; elastic's uniform-stiffness, symmetric pads
    contain shared's), so the exact margins order free >= elastic >= shared."""
    d = {lm: reference.lp_scene(_scene(_four_pads(lm), 130.0)).margin for lm in pads.LOAD_MODELS}
    assert d["free"] >= d["elastic"] - 1e-9 >= d["shared"] - 2e-9  # HiGHS' margins, its tolerance ~1e-9 N


# ----------------------------------------------------------------------------
# Gradients, compilations, files, errors.


def test_gradients_size_stiffness_pose_against_finite_differences():
    base = _four_pads("elastic", np.random.default_rng(4))

    def margin(theta):
        scale, k0, dx, turn = theta[0], theta[1], theta[2], theta[3]
        out = []
        for i, p in enumerate(base):
            c, s_ = jnp.cos(turn), jnp.sin(turn)
            Rz = jnp.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
            pos = jnp.asarray(p.position) + (jnp.array([dx, 0.0, 0.0]) if i == 0 else 0.0)
            tiles = pos + scale * (jnp.asarray(p.tile_positions) - jnp.asarray(p.position)) @ Rz.T
            k = jnp.asarray(p.stiffness).at[0, 1].multiply(k0) if i == 1 else jnp.asarray(p.stiffness)
            out.append(
                p.replace(
                    position=pos,
                    tile_positions=tiles,
                    rotation=Rz @ jnp.asarray(p.rotation),
                    tile_rotations=jnp.einsum("ij,tjk->tik", Rz, jnp.asarray(p.tile_rotations)),
                    stiffness=k,
                )
            )
        return gj.solve_scene(_scene(out, 110.0)).margin

    theta = jnp.array([1.0, 1.0, 0.0, 0.1])
    g = np.asarray(jax.grad(margin)(theta))
    for j in range(4):
        h = 1e-6
        e = np.zeros(4)
        e[j] = h
        fd = (float(margin(theta + e)) - float(margin(theta - e))) / (2 * h)
        assert abs(g[j] - fd) <= 2e-5 * max(1e-2, abs(fd)), (j, g[j], fd)


@contextlib.contextmanager
def _traces():
    events = []

    def listen(name, *_args, **_kw):
        if name == "/jax/core/compile/jaxpr_trace_duration":
            events.append(name)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        yield events
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)


def test_one_compilation_per_pad_structure():
    """A pad structure no other test builds (5 x 3 tiles, ``name`` "solo"): its first solve traces (the
    listener sees it), a second pad of that structure with other values traces nothing."""

    def solo(seed, incline):
        rng = np.random.default_rng(seed)
        pl = [
            pads.tiled_pad(
                ADH,
                (0.03, 0.02),
                (5, 3),
                position=(x, y, 0.0),
                stiffness=rng.uniform(0.5, 2.0, (15, 2)) * 1e4,
                name=f"solo{i}",
            )
            for i, (x, y) in enumerate(CORNERS)
        ]
        return _scene(pl, incline)

    a, b = solo(5, 95.0), solo(6, 140.0)
    assert a.structure() == b.structure()
    with _traces() as first:
        gj.solve_scene(a)
    with _traces() as events:
        sol = gj.solve_scene(b)
    assert first and bool(sol.converged) and events == []


def test_pad_file_round_trip():
    for lm in pads.LOAD_MODELS:
        p = _four_pads(lm, np.random.default_rng(7))[0]
        d = sc.scene_to_dict(_scene([p] + _four_pads("shared")[1:]))
        d["contacts"] = [pads.pad_to_dict(p)] + [c for c in d["contacts"] if not c["name"].startswith("pad0")]
        s = sc.scene_from_dict(d)
        want = p.contacts()
        for c, w in zip(s.contacts[: len(want)], want, strict=True):
            for key in ("position", "rotation", "A", "p", "basis"):
                np.testing.assert_array_equal(np.asarray(getattr(c, key)), np.asarray(getattr(w, key)))
            assert (c.name, c.basis_frame, c.margin_rows) == (w.name, w.basis_frame, w.margin_rows)


def _bad(**change):
    good = pads.tiled_pad(ADH, (0.02, 0.02), (2, 2))
    fields = {
        k: np.asarray(getattr(good, k))
        for k in ("position", "rotation", "tile_positions", "tile_rotations", "A", "p", "stiffness")
    }
    meta = dict(load_model="elastic", name="bad", model=good.model, margin_rows=good.margin_rows)
    for k, v in change.items():
        (meta if k in meta else fields)[k] = v
    return lambda: pads.Pad(**fields, **meta)


@pytest.mark.parametrize(
    "change,match",
    [
        (dict(tile_positions=np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.03, 0, 0]])), "collinear"),
        (dict(stiffness=np.array([[1e4, 1e4], [1e4, 0.0], [1e4, 1e4], [1e4, 1e4]])), "stiffness must be > 0"),
        (dict(tile_positions=np.array([[0.0, 0, 0], [0.01, 0, 0], [0.0, 0.01, 0.002], [0.01, 0.01, 0]])), "off it"),
        (dict(load_model="glued"), "load_model must be one of"),
        (
            dict(
                tile_positions=np.zeros((2, 3)),
                stiffness=np.ones((2, 2)),
                tile_rotations=np.stack([np.eye(3)] * 2),
                A=np.ones((2, 5, 3)),
                p=np.zeros((2, 5)),
            ),
            "at least 3 tiles",
        ),
    ],
)
def test_bad_pads_named_before_any_solve(change, match):
    with pytest.raises(ValueError, match=match):
        _bad(**change)()


# ----------------------------------------------------------------------------
# The experiments.


@pytest.mark.parametrize(
    "override,match",
    [
        ("experiment.pads.load_models=[glued]", "load_models"),
        ("experiment.pads.sides=[4,2]", "sides"),
        ("experiment.pads.stiffness=[1e4,0]", "stiffness"),
        ("experiment.pads.loss_fraction=1.5", "loss_fraction"),
        ("experiment.pads.pull_ratio=-0.1", "pull_ratio"),
    ],
)
def test_bad_pad_configs_are_named(override, match):
    from helpers import compose_config

    from gecko_sweeps.sections import ConfigError

    with pytest.raises(ConfigError, match=match):
        compose_config(["experiment=pad_scaling", override])


@pytest.mark.full
def test_pad_experiments_write_documented_files(tmp_path):
    """The four kinds end to end (small), pads.json re-checked from the file alone: every case's
    scene (pads read back by ``scene_from_dict``) by HiGHS (``reference.lp_scene``), its margin
    within 1e-6 N; every pad's tile forces (tile frames, from the file) hold the case's margin on
    every tile row to 1e-6 N and sum to a wrench the other contacts balance (HiGHS' margin is the
    same LP)."""
    import json

    from helpers import compose_config

    from gecko_sweeps.run import run_experiment

    small = ["solver.progress=false", f"out_dir={tmp_path}"]
    for kind, extra in [
        ("pad_scaling", ["experiment.pads.sides=[2,4,8]", "experiment.pads.draws=2"]),
        ("pads", ["experiment.pads.inclines.step=45"]),
        ("gripper", []),
        ("tile_loss", ["experiment.pads.loss_draws=6", "experiment.pads.loss_grid=[4,4]"]),
    ]:
        s = run_experiment(compose_config([f"experiment={kind}", *small, *extra]), str(tmp_path / kind))
        assert s["statement"]
    data = json.load(open(tmp_path / "pads.json"))
    assert set(data["curves"]) == {"pad_scaling", "pads", "gripper", "tile_loss"}
    assert (tmp_path / "pads.png").exists()
    assert data["curves"]["pad_scaling"]["exponent"]["shared"] == pytest.approx(0.0, abs=1e-6)
    checked = 0
    for c in data["cases"]:
        scene = sc.scene_from_dict(c["scene"], where=c["name"])
        ref = reference.lp_scene(scene)
        assert ref.status == 0 and abs(ref.margin - c["margin"]) <= 1e-6, c["name"]
        entries = {d["name"]: d for d in c["scene"]["contacts"] if "tiles" in d}
        for name, tf in c["tile_forces"].items():
            tiles = entries[name]["tiles"]
            assert len(tf) == len(tiles)
            for t, f in zip(tiles, tf, strict=True):
                A, p = np.asarray(t["rows"]), np.asarray(t["p"])
                d = (A @ np.asarray(f) - p) / np.linalg.norm(A, axis=1)
                assert d.min() >= c["margin"] - 1e-6, (c["name"], name)
        checked += 1
    assert checked >= 10
    # The curves from the file's own fields (HiGHS' load LP, 1e-6 relative: its tolerance at loads of
    # order 1 N; the margins 1e-6 N).
    cases = {c["name"]: c for c in data["cases"]}
    for c in data["cases"]:
        if "capacity_N" in c:  # pad_scaling: the pad alone, its largest load along direction
            w = np.concatenate([c["direction"], np.zeros(3)])
            ref = reference.lp_load(sc.scene_from_dict(c["scene"]), [w], [1.0], [(None, c["cap_N"])]).value
            assert abs(ref - c["capacity_N"]) <= 1e-6 * max(1.0, ref), c["name"]
        if "capacities" in c:  # gripper: each load's capacity on the case's scene (pull-out: its own mass)
            s = sc.scene_from_dict(c["scene"])
            for load, v in c["capacities"].items():
                if load == "moment_x_Nm" and v == 0.0 and 3 not in s.wrench_rows:
                    continue  # the jaws cannot twist about their line: the row is dropped
                one = s.replace(mass=c["pull_out_mass_kg"]) if load == "pull_out_N" else s
                ref = reference.lp_load(one, [np.asarray(c["wrenches"][load])], [1.0], [(None, c["cap"])]).value
                assert abs(ref - v) <= 1e-6 * max(1.0, abs(ref)), (c["name"], load)
    cv = data["curves"]["pads"]
    i = 1  # an incline that is no case's (the cases are at 90 and 135 deg)
    for key in ("point_aligned", "elastic_reversed"):
        name = next(n for n in cases if n.startswith(f"pads_{key}_"))
        s = sc.scene_from_dict(cases[name]["scene"]).replace(gravity=np.asarray(cv["gravity_body"][i]))
        assert abs(reference.lp_scene(s).margin - cv["margin"][key][i]) <= 1e-6
    tl = data["curves"]["tile_loss"]
    for m, entry in tl["intact_pad"].items():
        intact = pads.pad_from_dict(entry)
        c0 = tl["intact"][m]["capacity_N"]
        for j in (0, len(tl["lost_tiles"]) - 1):
            keep = np.setdiff1d(np.arange(intact.n_tiles), tl["lost_tiles"][j])
            x = np.asarray(intact.tile_positions)[keep]
            point = np.asarray(intact.position) if m == "elastic" else x.mean(0)
            hurt = intact.replace(
                position=point - point,
                tile_positions=x - point,
                **{f: np.asarray(getattr(intact, f))[keep] for f in ("tile_rotations", "A", "p", "stiffness")},
            )
            rows = (0, 1, 2) if m == "shared" else sc.WRENCH_ROWS
            s = sc.Scene(hurt.contacts(), np.array([0.0, 0.0, -1.0]), 1e-6, rows)
            w = np.concatenate([tl["direction"], np.zeros(3)])
            ref = reference.lp_load(s, [w], [1.0], [(None, 2.0 * c0)]).value
            assert abs(ref / c0 - tl["kept"][m][j]) <= 1e-6, (m, j)


def test_view_draws_a_scene_with_pads():
    """gecko-view's drawing of a pad scene: the binding row's distance (the pads' rows read the moment)
    is the exact margin (HiGHS, 1e-6 N); a pad draws no force polytope of its own."""
    from gecko_jax.workflows.view import _geometry, _server

    s = _scene(_four_pads("elastic", np.random.default_rng(8)), 100.0)
    w, answer = _server.solve(s, EXACT)
    assert w.shape == (s.n_contacts, 6) and answer["converged"]
    d = _geometry.draw(s, w, answer=answer)
    assert d.binding is not None and abs(d.binding.distance - reference.lp_scene(s).margin) <= 1e-6
    assert not any(m.name.startswith("limits/pad") for m in d.meshes)


def test_risk_strength_on_pads():
    """A ``free`` pad's tiles are contacts with their own strength rows (tile-level random strength);
    a wrench pad's rows are composed with its load map, which ``strength_std`` refuses by name."""
    from gecko_jax.analyses import risk

    free = _scene(_four_pads("free"))
    std = risk.strength_std(free, 0.01)
    assert len(std) == free.n_contacts and all(int(np.count_nonzero(s)) == 1 for s in std)
    with pytest.raises(ValueError, match="is a pad"):
        risk.strength_std(_scene(_four_pads("elastic")), 0.01)


def _sticky_legs():
    import os

    from gecko_jax.model import urdf

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    return urdf.load_urdf(
        os.path.join(root, "configs", "robot", "stickybot_legs.urdf"),
        ["fr_foot", "fl_foot", "rl_foot", "rr_foot"],
        tail="tail_tip",
    )


def test_rotational_jacobian_against_finite_differences():
    """``legs.rotational_jacobians``: each column is the last link's angular velocity per joint rate,
    against central differences of ``leg_kinematics``' rotations (step 1e-6 rad): 1e-8."""
    from gecko_jax.model import legs

    robot = _sticky_legs()
    rng = np.random.default_rng(9)
    q = tuple(rng.uniform(-0.3, 0.3, leg.n_joints) for leg in robot.legs)
    Jw = legs.rotational_jacobians(robot, q)
    for i, leg in enumerate(robot.legs):
        for k in range(leg.n_joints):
            e = np.zeros(leg.n_joints)
            e[k] = 1e-6
            Rp = np.asarray(legs.leg_kinematics(leg, q[i] + e)[2][-1])
            Rm = np.asarray(legs.leg_kinematics(leg, q[i] - e)[2][-1])
            R0 = np.asarray(legs.leg_kinematics(leg, q[i])[2][-1])
            W = (Rp - Rm) @ R0.T / 2e-6  # skew(omega)
            omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
            np.testing.assert_allclose(np.asarray(Jw[i])[:, k], omega, atol=1e-8)


def test_legs_carry_pads_against_highs_with_torques_from_the_mechanics():
    """Legs holding elastic pads rigidly: the torque rows read the pad's moment through the rotational
    Jacobian. HiGHS on the pad scene with torque rows written here from the mechanics, ``tau = J^T F +
    J_omega^T M`` (body frame, M about the foot), each at distance ``(tau_max -+ tau) / |J_k|``: the
    margins agree to 1e-6 N; the solution's own torques keep every torque row's distance >= the margin."""
    from gecko_jax.model import legs

    robot = _sticky_legs()
    q = legs.zero_posture(robot)
    scale = 0.3  # torque limits low enough that they bind
    robot = legs.with_tau_max(robot, [scale * np.asarray(leg.tau_max) for leg in robot.legs])
    base = sc.from_robot(legs.robot_at(robot, q), ADH, 100.0, np.array([25.0, -25.0, 160.0, -160.0]), tail="support")
    feet = [  # each pad turned with its foot: its frame is not the body's
        pads.tiled_pad(
            ADH,
            (0.02, 0.03),
            (2, 3),
            position=np.asarray(c.position),
            rotation=np.asarray(c.rotation),
            load_model="elastic",
            name=c.name,
        )
        for c in base.contacts[:4]
    ]
    bare = base.replace(contacts=sum((f.contacts() for f in feet), ()) + base.contacts[4:])
    s = legs.actuate(bare, robot, q)
    sol = gj.solve_scene(s, settings=EXACT)
    assert bool(sol.converged)
    assert float(gj.solve_scene(bare, settings=EXACT).lower) > float(sol.lower) + 1e-3  # the torque rows bind
    J, Jw = legs.jacobians(robot, q), legs.rotational_jacobians(robot, q)
    nv = reference.scene_unknowns(bare) + 1
    A_eq, b_eq, A_ub, b_ub = reference.scene_constraints(bare, nv, nv - 1)
    rows, rhs = [A_ub], [b_ub]
    for i, leg in enumerate(robot.legs):
        Ji, Jwi = np.asarray(J[i]), np.asarray(Jw[i])
        for k in range(leg.n_joints):
            nrm = np.linalg.norm(Ji[:, k])
            for sign in (1.0, -1.0):
                row = np.zeros(nv)
                row[6 * i : 6 * i + 3] = sign * Ji[:, k] / nrm
                row[6 * i + 3 : 6 * i + 6] = sign * Jwi[:, k] / nrm
                row[-1] = 1.0
                rows.append(row[None])
                rhs.append(np.array([float(np.asarray(leg.tau_max)[k]) / nrm]))
    cost = np.zeros(nv)
    cost[-1] = -1.0
    res = linprog(
        cost,
        A_ub=np.vstack(rows),
        b_ub=np.concatenate(rhs),
        A_eq=A_eq,
        b_eq=b_eq,
        bounds=[(None, None)] * nv,
        method="highs",
    )
    assert res.status == 0 and abs(float(sol.lower) + res.fun) <= 1e-6
    for i, leg in enumerate(robot.legs):
        R = np.asarray(s.contacts[i].rotation)
        F, M = R @ np.asarray(sol.forces[i]), R @ np.asarray(sol.moments[i])
        tau = np.asarray(J[i]).T @ F + np.asarray(Jw[i]).T @ M
        d = (np.asarray(leg.tau_max) - np.abs(tau)) / np.linalg.norm(np.asarray(J[i]), axis=0)
        assert d.min() >= float(sol.lower) - 1e-6


def test_step_with_pad_feet_against_highs():
    """The climbing step with elastic and shared pad feet: every sample against HiGHS on its own LP
    written here (the attached pads placed at their feet; a preloading pad's normal force held by an
    equality; a releasing pad's rows hard, scaled by its release factor, with ``F_N <= release * cap``;
    the d'Alembert load): within the step's gap bound ``m / t_final``; the preload held to 1e-9 N and a
    swinging pad carries nothing (1e-9 N). Least effort at half the max margin: its objective (the
    weighted unknowns, a shared pad's ``n^2``) equals the effort of its forces within its gap bound."""
    from gecko_jax.analyses import gait

    robot = gj.stickybot()
    tile = gj.DirectionalAdhesion(1.0, 25.0, 0.5)
    step = gait.trot_step(robot, incline_deg=90.0, foot_angles_deg=[-10.0, 10.0, 0.0, 0.0], samples_per_phase=4)
    modes = np.asarray(step.mode)
    for lm in ("elastic", "shared"):
        foot = pads.tiled_pad(tile, (0.02, 0.03), (2, 3), load_model=lm, name="foot")
        sol = gait.max_margin(robot, foot, step)
        assert np.all(np.asarray(sol.status) == 0)
        fn = np.asarray(sol.forces_foot)[..., 2]
        pre = modes == gait.PRELOAD
        np.testing.assert_allclose(fn[pre], np.asarray(step.preload)[pre], atol=1e-9)
        assert np.max(np.abs(np.asarray(sol.forces_body)[modes == gait.SWING])) <= 1e-9
        checked = 0
        rel = np.asarray(step.release)
        for i in range(step.n_samples):
            x, phi = np.asarray(step.foot_positions)[i], np.deg2rad(np.asarray(step.foot_angles_deg)[i])
            cs = []
            for j in range(4):
                if modes[i, j] == gait.SWING or (modes[i, j] == gait.RELEASE and rel[i, j] <= 0):
                    continue
                R = np.asarray(sc.foot_rotation(phi[j]))
                placed = foot.replace(
                    position=x[j],
                    rotation=R,
                    tile_positions=x[j] + np.asarray(foot.tile_positions) @ R.T,
                    tile_rotations=np.einsum("ij,tjk->tik", R, np.asarray(foot.tile_rotations)),
                    name=f"foot{j + 1}",
                )
                c = placed.contacts()[0]
                if modes[i, j] == gait.RELEASE:  # release * (its rows, F_N <= cap), outside the margin
                    cap = float(np.asarray(step.release_cap))
                    c = c.replace(
                        A=np.vstack([np.asarray(c.A), [[0.0, 0.0, -1.0, 0.0, 0.0, 0.0]]]),
                        p=np.concatenate([rel[i, j] * np.asarray(c.p), [-rel[i, j] * cap]]),
                        margin_rows=(False,) * (c.n_rows + 1),
                    )
                cs.append((j, c))
            tail = sc.contact(gj.Unilateral(), robot.tail_position, name="tail")
            s = sc.Scene(
                tuple(c for _, c in cs) + (tail,),
                sc.gravity_from_incline(np.deg2rad(float(step.incline_deg[i]))),
                robot.mass,
                inertial=np.concatenate([robot.mass * np.asarray(step.com_accel)[i], np.zeros(3)]),
            )
            nv = reference.scene_unknowns(s) + 1
            A_eq, b_eq, A_ub, b_ub = reference.scene_constraints(s, nv, nv - 1)
            eqs, rhs = [A_eq], [b_eq]
            for jj, (j, _) in enumerate(cs):
                if modes[i, j] == gait.PRELOAD:  # the pad's body-frame z force (its normal) held
                    row = np.zeros(nv)
                    row[6 * jj + 2] = 1.0
                    eqs.append(row[None])
                    rhs.append([float(np.asarray(step.preload)[i, j])])
            cost = np.zeros(nv)
            cost[-1] = -1.0
            res = linprog(
                cost,
                A_ub=A_ub,
                b_ub=b_ub,
                A_eq=np.vstack(eqs),
                b_eq=np.concatenate(rhs),
                bounds=[(None, None)] * nv,
                method="highs",
            )
            assert res.status == 0
            assert abs(-res.fun - float(sol.margin[i])) <= float(sol.gap_bound[i]), (lm, i)
            checked += 1
        assert checked == step.n_samples and np.any(modes == gait.RELEASE)
        floor = 0.5 * float(np.min(np.asarray(sol.margin)))
        le = gait.least_effort(robot, foot, step, floor)
        assert np.all(np.asarray(le.status) == 0)
        np.testing.assert_allclose(np.asarray(le.value), np.asarray(le.effort), atol=float(le.gap_bound[0]) + 1e-9)
        assert np.all(np.asarray(le.margin) >= floor - 1e-9)  # the floor is a constraint of the effort QP


def test_committed_probability_on_pads_against_slsqp():
    """The committed hold probability of a scene with elastic pads, a random strength on each pad's
    tiles' F_max rows given by hand (one sigma per row, tile by tile): against scipy's SLSQP with the
    exact log_ndtr (``reference.slsqp_committed``), 1e-6 in log P (risk's tolerance)."""
    pad_list = _four_pads("elastic", np.random.default_rng(10))
    s = _scene(pad_list, 90.0)
    # Eq. 1's cap F_max - F_T >= 0 is each tile's row 3 (of 4): a sigma of 0.1 N on it (F_max 0.33 N).
    p_std = [np.tile([0.0, 0.0, 0.0, 0.1], p.n_tiles) for p in pad_list]
    cp = gj.committed_probability(s, p_std)
    assert bool(cp.converged)
    ref = reference.slsqp_committed(s, p_std)
    assert -20.0 < ref < -1e-6 and abs(float(cp.log_p) - ref) <= 1e-6  # a probability strictly inside (0, 1)


def test_rotated_pad_scene_keeps_its_margin():
    """``rotate_scene`` turns a pad's frame, not its contact-frame wrench basis: HiGHS' margin unchanged (1e-9 N)."""
    s = _scene(_four_pads("elastic", np.random.default_rng(11), tilt=True), 110.0)
    c, s_ = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]) @ np.array([[1.0, 0, 0], [0, c, -s_], [0, s_, c]])
    turned = jax.tree_util.tree_map(np.asarray, sc.rotate_scene(s, R))
    assert abs(reference.lp_scene(turned).margin - reference.lp_scene(s).margin) <= 1e-9


def test_misuse_of_pads_is_named():
    """A scene whose pad contact changed since it was built is not written as that pad; a step's pad
    template off its foot's plane is refused; a pad's row distances need its moment."""
    from gecko_jax.analyses import gait
    from gecko_jax.workflows.view import _geometry

    pad_list = _four_pads("elastic")
    s = _scene(pad_list)
    c0 = s.contacts[0]
    moved = s.replace(contacts=(c0.replace(p=np.asarray(c0.p) - 0.1),) + s.contacts[1:])
    with pytest.raises(ValueError, match="not what the pad builds"):
        pads.pad_scene_to_dict(moved, pad_list)
    assert pads.pad_scene_to_dict(s, pad_list)["contacts"][0]["load_model"] == "elastic"
    tilted = pads.tiled_pad(
        ADH, (0.02, 0.02), (2, 2), rotation=np.asarray(sc.frame_from_normal([0.3, 0, 1.0], [0, 1.0, 0]))
    )
    step = gait.trot_step(gj.stickybot(), samples_per_phase=2)
    with pytest.raises(ValueError, match="built in its foot's frame"):
        gait.max_margin(gj.stickybot(), tilted, step)
    with pytest.raises(ValueError, match="reads its moment too|rows read its moment"):
        _geometry.contact_distances(c0, np.zeros(3))
