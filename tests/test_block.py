"""The block form of the margin LP (``gecko_jax.solve._block``, ``BarrierSettings(form="block")``).

References and tolerances:

* the Newton system: numpy's LAPACK solve of the full bordered KKT matrix, assembled
  column by column from the block form's own products, on random row weights ``D`` in
  [0.1, 10] (condition numbers ~1e2-1e4): 1e-10 relative (a backward-stable solve of a
  well-conditioned system, after one refinement step, is accurate to a few hundred ulps);
* the iterates: the nullspace form's (``form="nullspace"``), the same Newton directions in
  exact arithmetic; the first four steps agree to 1e-8 N (early iterates are far from the
  vertex, the systems well conditioned; rounding in the nullspace SVD is ~1e-13);
* margins: HiGHS (``gecko_jax.solve.reference.lp_scene_margin``, scipy's ``linprog``): a
  converged smoothed point certifies ``0 <= d* - margin <= 1.125 m / t_final`` (the
  barrier optimum's gap is ``m / t_final``; the headroom is the decrement tolerance's) plus
  1e-9 N of rounding;
* gradients: central finite differences of the margin (smooth in smoothed mode), step 1e-5
  in the scene's mass and gravity: error ``O(h^2 f''') ~ 1e-9`` plus the barrier point's
  centring error (decrement <= 1e-3, the converged test): 1e-4 relative.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gecko_jax as gj
from gecko_jax.model import scene as sc
from gecko_jax.solve import _block, _crossover, _form, _interior, _kernel, _linear, _schedule, reference

ADH = gj.DirectionalAdhesion(1.0, 25.0, 3.0)


def ring(n: int, tail: bool = True) -> gj.Robot:
    a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    feet = np.stack([0.12 * np.cos(a), 0.2 * np.sin(a), np.zeros(n)], 1)
    return gj.Robot(feet, 0.37, np.array([0.0, -0.3, 0.0]) if tail else None)


def ring_scene(n: int, points: int, seed: int = 0, flat: bool = True) -> sc.Scene:
    rng = np.random.default_rng(seed)
    scene = sc.from_robot(ring(n), ADH, rng.uniform(0, 180, points), rng.uniform(-180, 180, (points, n)))
    return sc.broadcast_flat(scene, (points,), np.float64) if flat else scene


def mixed_scene(points: int, seed: int = 1) -> sc.Scene:
    """Adhesive feet (4 rows), Coulomb feet with a cap (6 rows), a microspine toe and a tail
    (1 row, 1 unknown): four groups of different row counts, on a wall."""
    rng = np.random.default_rng(seed)
    contacts = []
    for j in range(4):
        R = np.asarray(sc.foot_rotation(rng.uniform(-np.pi, np.pi, points)))
        contacts.append(sc.contact(ADH, [0.1 * (-1) ** j, 0.15 * (j // 2 * 2 - 1), 0.0], R))
    for j in range(3):
        contacts.append(sc.contact(gj.Coulomb(0.6, fn_max=5.0), [0.05 * j - 0.05, 0.25, 0.0]))
    contacts.append(sc.contact(gj.Microspine(15.0, 20.0, 4.0), [0.0, -0.2, 0.0]))
    contacts.append(sc.contact(gj.Unilateral(), [0.0, -0.3, 0.0]))
    inc = np.radians(rng.uniform(0, 150, points))
    gravity = np.stack([np.zeros(points), -np.sin(inc), -np.cos(inc)], 1)
    scene = sc.Scene(tuple(contacts), gravity, np.full(points, 0.37))
    return sc.broadcast_flat(scene, (points,), np.float64)


def block_rows(scene):
    lay = _block.layout(scene.structure())
    return _block.BlockRows(*_block.chunk_groups(scene, lay), lay), lay


def dense_kkt(rows):
    """The block form's ``B (m, K, nb)`` and ``E (r, K - 1, nb)``, column by column from its products."""
    m, K, nb = rows.shape
    cols = [jnp.zeros((K, nb)).at[j].set(1.0) for j in range(K)]
    B = np.stack([np.asarray(rows.matvec(c)) for c in cols], 1)
    E = np.stack([np.asarray(rows.wrench(c)) for c in cols[:-1]], 1)
    return B, E


@pytest.mark.parametrize("make", [lambda: ring_scene(3, 4), lambda: ring_scene(12, 4), lambda: mixed_scene(4)])
def test_newton_system_matches_the_bordered_kkt(make):
    scene = make()
    rows, _ = block_rows(scene)
    m, K, nb = rows.shape
    rng = np.random.default_rng(3)
    D = rng.uniform(0.1, 10.0, (m, nb))
    g = rng.normal(size=(K, nb))
    x = np.asarray(jax.jit(lambda D, g: rows.solve(rows.factor(D), g))(jnp.asarray(D), jnp.asarray(g)))
    B, E = dense_kkt(rows)
    r = E.shape[0]
    for p in range(nb):
        H = B[:, :, p].T @ (D[:, p, None] * B[:, :, p])
        Ep = np.concatenate([E[:, :, p], np.zeros((r, 1))], 1)
        kkt = np.block([[H, Ep.T], [Ep, np.zeros((r, r))]])
        ref = np.linalg.solve(kkt, np.concatenate([g[:, p], np.zeros(r)]))[:K]
        assert np.max(np.abs(x[:, p] - ref)) <= 1e-10 * np.max(np.abs(ref))


def test_layout_groups_contacts_by_structure_and_maps_back():
    scene = mixed_scene(2)
    lay = _block.layout(scene.structure())
    assert [(g.k, g.q, g.n) for g in lay.groups] == [(4, 3, 4), (6, 3, 3), (5, 3, 1), (1, 1, 1)]
    assert sorted(lay.perm) == list(range(scene.structure().n_unknowns))
    assert sorted(lay.row_perm) == list(range(scene.n_rows))
    # The block form's rows, mapped back, are the scene's own (statics.scene_rows).
    rows, _ = block_rows(scene)
    B, _ = dense_kkt(rows)
    A_hat, _ = jax.vmap(gj.model.statics.scene_rows)(scene)
    back = B[np.asarray(lay.row_perm)][:, np.asarray(lay.perm)].transpose(2, 0, 1)
    np.testing.assert_allclose(back, np.asarray(A_hat), rtol=0, atol=1e-15)


def test_exact_mode_takes_the_nullspace_form():
    with pytest.raises(ValueError, match="form 'block' in exact mode is its own method"):
        gj.BarrierSettings.exact(form="block", method="simplex")
    with pytest.raises(ValueError, match="BarrierSettings.form must be one of"):
        gj.BarrierSettings(form="dense")
    st = ring_scene(_form.BLOCK_CONTACTS, 1).structure()
    small = ring_scene(_form.BLOCK_CONTACTS - 2, 1).structure()
    assert _form.form_of(st, gj.BarrierSettings(), jnp.float64) == "block"
    assert _form.form_of(st, gj.BarrierSettings(), jnp.float32) == "nullspace"
    assert _form.form_of(small, gj.BarrierSettings(), jnp.float64) == "nullspace"
    assert _form.form_of(st, gj.BarrierSettings.exact()) == "nullspace"
    assert _form.form_of(st, gj.BarrierSettings(), jnp.float64, gj.Schedule(refill=True)) == "nullspace"


SMOOTHED = gj.BarrierSettings()


def _check_against_highs(scene, sol, settings=SMOOTHED):
    ref = reference.lp_scene_margin(jax.tree_util.tree_map(np.asarray, scene))
    conv = np.asarray(sol.converged)
    assert conv.all()
    gap = np.asarray(ref) - np.asarray(sol.margin)
    bound = 1.125 * scene.n_rows / settings.t_final + 1e-9
    assert np.all(gap >= -1e-9) and np.all(gap <= bound), (gap.min(), gap.max(), bound)
    assert np.all(np.asarray(sol.lower) <= ref + 1e-9) and np.all(ref <= np.asarray(sol.upper) + 1e-9)


def test_margins_of_16_contacts_against_highs():
    scene = ring_scene(16, 24)
    _check_against_highs(scene, gj.solve_scene(scene, settings=gj.BarrierSettings(form="block")))


def test_mixed_model_scene_against_highs_and_the_nullspace_form():
    scene = mixed_scene(24)
    block = gj.solve_scene(scene, settings=gj.BarrierSettings(form="block"))
    _check_against_highs(scene, block)
    dense = gj.solve_scene(scene, settings=gj.BarrierSettings(form="nullspace"))
    np.testing.assert_allclose(np.asarray(block.margin), np.asarray(dense.margin), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(np.asarray(block.iterations), np.asarray(dense.iterations))


@pytest.mark.full
@pytest.mark.parametrize("n", [4, 64])
def test_margins_against_highs(n):
    scene = ring_scene(n, 16, seed=n)
    _check_against_highs(scene, gj.solve_scene(scene, settings=gj.BarrierSettings(form="block")))


@pytest.mark.full
@pytest.mark.parametrize("n", [3, 8, 24, 64])
def test_first_iterates_match_the_nullspace_form(n):
    raw = ring_scene(n, 4, seed=n, flat=False)
    scene = sc.broadcast_flat(raw, (4,), np.float64)
    st = gj.BarrierSettings()
    rows, lay = block_rows(scene)
    cb = rows.offsets()
    static = _form.static_of(raw, st)
    basis, per_point = _form.scene_basis(raw, scene, jnp.float64)
    assert not per_point
    Bd, cd, Cp = _form._chunk_rows(scene, basis, static)
    dense = _linear.DenseRows(Bd, _kernel._kernel(False))
    mask = np.asarray(static.mask)
    sb = _interior._ip_start(rows, cb, st, lay.mask)
    sd = _interior._ip_start(dense, cd, st, mask)
    N, perm = np.asarray(basis[0]), np.asarray(lay.perm)
    for _ in range(4):
        C_block = np.asarray(sb.z[:-1])[perm]
        C_dense = np.asarray(Cp).T + N @ np.asarray(sd.z[:-1])
        np.testing.assert_allclose(C_block, C_dense, rtol=0, atol=1e-8)
        np.testing.assert_allclose(np.asarray(sb.z[-1]), np.asarray(sd.z[-1]), rtol=0, atol=1e-8)
        sb = _interior._ip_step(rows, cb, sb, st, lay.mask)
        sd = _interior._ip_step(dense, cd, sd, st, mask)


@pytest.mark.full
def test_gradients_of_16_contacts_against_finite_differences():
    base = ring_scene(16, 6, seed=5)
    st = gj.BarrierSettings(form="block")

    def total(mass, tilt):
        g = base.gravity + tilt * jnp.asarray([1.0, 0.0, 0.0])
        g = g / jnp.linalg.norm(g, axis=-1, keepdims=True)
        return jnp.sum(gj.solve_scene(base.replace(mass=mass, gravity=g), settings=st).margin)

    mass = jnp.asarray(base.mass)
    grad = jax.grad(total, argnums=(0, 1))(mass, 0.0)
    h = 1e-5
    for i in range(3):
        e = jnp.zeros_like(mass).at[i].set(h)
        fd = (total(mass + e, 0.0) - total(mass - e, 0.0)) / (2 * h)
        assert abs(float(grad[0][i]) - float(fd)) <= 1e-4 * max(1.0, abs(float(fd)))
    fd = (total(mass, h) - total(mass, -h)) / (2 * h)
    assert abs(float(grad[1]) - float(fd)) <= 1e-4 * max(1.0, abs(float(fd)))
    # The nullspace form's gradient is the same quantity.
    dense = jax.grad(
        lambda m: jnp.sum(gj.solve_scene(base.replace(mass=m), settings=gj.BarrierSettings(form="nullspace")).margin)
    )(mass)
    np.testing.assert_allclose(np.asarray(grad[0]), np.asarray(dense), rtol=1e-6, atol=1e-9)


@pytest.mark.full
def test_float32_and_mixed_precision_at_32_contacts():
    scene = ring_scene(32, 16, seed=7)
    ref = np.asarray(reference.lp_scene_margin(jax.tree_util.tree_map(np.asarray, scene)))
    st32 = gj.BarrierSettings.for_dtype(jnp.float32)
    s32 = gj.solve_scene(
        scene,
        settings=gj.BarrierSettings(t_final=st32.t_final, max_iter=st32.max_iter, form="block"),
        dtype=jnp.float32,
    )
    conv = np.asarray(s32.converged)
    assert conv.mean() >= 0.9
    gap = ref[conv] - np.asarray(s32.margin, float)[conv]
    # float32: 2 m / t_final (BarrierSettings.bracket_tol's float32 default) plus 256 ulps of the force scale.
    bound = 2.0 * scene.n_rows / st32.t_final + 256 * float(jnp.finfo(jnp.float32).eps) * (1 + 0.37 * 9.81 + 3.0)
    assert np.all(gap >= -bound) and np.all(gap <= bound)
    mixed = gj.solve_scene(
        scene,
        settings=gj.BarrierSettings(t_final=st32.t_final, max_iter=st32.max_iter, form="block"),
        precision="mixed",
    )
    assert np.asarray(mixed.converged).all()
    gap = ref - np.asarray(mixed.margin)
    assert np.all(gap >= -1e-6) and np.all(gap <= bound)


# ----------------------------------------------------------------------------
# The exact LP in the block form: a barrier point, then a crossover to its vertex (_crossover).
#
# Reference: HiGHS (lp_scene_margin) at every point. A certified vertex is the LP optimum to
# rounding (its bracket's width is the vertex certificate's, ~1e-13 N), so 1e-9 N covers HiGHS's
# own feasibility tolerance; the simplex's vertex (the same LP, another method) to 1e-9 N too.

EXACT_BLOCK = gj.BarrierSettings.exact(form="block")


def _check_exact_against_highs(scene, sol, share=1.0):
    ref = np.asarray(reference.lp_scene_margin(jax.tree_util.tree_map(np.asarray, scene)))
    conv = np.asarray(sol.converged)
    assert conv.mean() >= share, conv.mean()
    np.testing.assert_allclose(np.asarray(sol.margin)[conv], ref[conv], rtol=0, atol=1e-9)
    assert np.all(np.isnan(np.asarray(sol.margin)[~conv]))
    width = np.asarray(sol.upper - sol.lower)[conv]
    assert np.all(width <= 1e-7), width.max()


@pytest.mark.parametrize("n", [4, pytest.param(16, marks=pytest.mark.full)])
def test_exact_block_crossover_against_highs(n):
    scene = ring_scene(n, 48, seed=7)
    sol = gj.solve_scene(scene, settings=EXACT_BLOCK)
    _check_exact_against_highs(scene, sol)
    simplex = gj.solve_scene(scene, settings=gj.BarrierSettings.exact(method="simplex"))
    np.testing.assert_allclose(np.asarray(sol.margin), np.asarray(simplex.margin), rtol=0, atol=1e-9)


def test_exact_block_hands_what_its_crossover_does_not_certify_to_the_simplex(monkeypatch):
    """A barrier point far from the optimal face (t = 30: its slacks do not tell the binding rows
    apart) gives the crossover wrong working sets. Alone, the crossover flags those points (NaN,
    never a wrong number); the solve re-solves them by the simplex (up to its capacity), so more
    come back certified, each HiGHS's optimum. Each solve is traced afresh (its own jit), so it
    sees the patched constants."""
    monkeypatch.setattr(_crossover, "CROSSOVER_T_FINAL", 30.0)
    monkeypatch.setattr(_schedule, "CROSSOVER_CAPACITY", 0.5)
    scene = ring_scene(5, 64, seed=8)

    def solve():
        return jax.jit(lambda s: _schedule.solve_scene_unchecked(s, EXACT_BLOCK, jnp.float64))(scene)

    full = solve()
    with monkeypatch.context() as m:
        m.setattr(_schedule, "_resolve_flagged", lambda sol, *args: sol)
        alone = solve()
    n_alone, n_full = int(np.sum(np.asarray(alone.converged))), int(np.sum(np.asarray(full.converged)))
    assert n_alone < 64 and n_full > n_alone, (n_alone, n_full)
    _check_exact_against_highs(scene, alone, share=0.0)
    # Every flagged point up to the capacity (32) comes back from the simplex, certified.
    assert n_full == min(64, n_alone + 32), (n_alone, n_full)
    _check_exact_against_highs(scene, full, share=0.0)


def _planted_vertex(counts, nb=6, seed=0, extra=0, lift=None):
    """A block-form LP of ``len(counts)`` contacts (4 unit rows over 3 unknowns each, every row a
    margin row, 6 equilibrium rows) with a vertex ``z*`` planted on a working set of ``counts[c]``
    rows of contact ``c`` (``3 n + 1 - 6 + extra`` in all; slack 0 there, 0.5-1.5 N on the others), and a
    point ``z0`` 1e-6 off it, so that its rows of least slack are the working set; returns
    ``(rows, z*, z0, _crossover.vertex(rows, z0))``."""
    rng = np.random.default_rng(seed)
    k, q, n, r = 4, 3, len(counts), 6
    assert sum(counts) == q * n + 1 - r + extra
    A = rng.normal(size=(k, q, n, nb))
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    E = rng.normal(size=(r, q, n, nb))
    f = rng.normal(size=(q, n, nb))
    d = rng.normal(size=nb)
    work = np.zeros((k, n, nb), bool)
    for c, count in enumerate(counts):
        work[:count, c] = True
    slack = np.where(work, 0.0, rng.uniform(0.5, 1.5, (k, n, nb)))
    p = np.einsum("kqnb,qnb->knb", A, f) - d - slack
    b = np.einsum("rqnb,qnb->rb", E, f)
    lay = _block.Layout((_block.Group(tuple(range(n)), k, q, (1.0,) * k),), r, (), ())
    args = tuple(jnp.asarray(x) for x in (A, p, E, b))
    rows = _block.BlockRows((_block.GroupRows(*args[:3]),), args[3], lay)
    z_star = np.concatenate([f.reshape(q * n, nb), d[None]])
    z0 = z_star + 1e-6 * rng.normal(size=z_star.shape)
    if lift is not None:
        # Row ``lift = (row, contact)``'s slack raised by 1e-5 N: it comes last of the tight rows.
        kk, cc = lift
        z0[np.arange(q) * n + cc] += 1e-5 * A[kk, :, cc]

    @jax.jit
    def vertex(A, p, E, b, z):
        # One compiled program (op by op, the crossover's many small operations take seconds).
        return _crossover.vertex(_block.BlockRows((_block.GroupRows(A, p, E),), b, lay), z)

    return rows, z_star, z0, vertex(*args, jnp.asarray(z0))


@pytest.mark.parametrize("counts", [(3, 2, 2, 0), (4, 2, 1, 0)], ids=["independent", "a-dependent-row"])
def test_crossover_vertex_is_the_dense_solve_of_its_working_rows(counts):
    """``_crossover.vertex`` (contact by contact: Gram-Schmidt, an ``(r + 1) x (r + 1)`` normal
    system) against numpy's LU solve of the dense square system ``[B_W; E 0] z = (-c_W, b)`` and
    of its transpose for the multipliers (``B_W^T lam + [E^T; 0] nu = -e``), on a planted vertex:
    with a contact whose 4 working rows over 3 unknowns leave an equation in ``d`` alone, and
    without. The systems' condition is below 1e4 here: agreement to 1e-10 (a backward-stable
    solve gives ~1e-12; the normal system squares the condition, which the refinement step
    undoes)."""
    rows, z_star, z0, v = _planted_vertex(counts)
    assert np.asarray(v.solved).all()
    B, E = dense_kkt(rows)
    c = np.asarray(rows.offsets())
    m, K, nb = B.shape
    r = E.shape[0]
    s0 = np.einsum("mkb,kb->mb", B, z0) + c
    for j in range(nb):
        W = np.argsort(s0[:, j])[: K - r]
        M = np.concatenate([B[W, :, j], np.concatenate([E[:, :, j], np.zeros((r, 1))], 1)])
        assert np.linalg.cond(M) < 1e4
        z = np.linalg.solve(M, np.concatenate([-c[W, j], np.asarray(rows.b)[:, j]]))
        np.testing.assert_allclose(z, z_star[:, j], rtol=0, atol=1e-10)
        np.testing.assert_allclose(np.asarray(v.z)[:, j], z, rtol=0, atol=1e-10)
        lam = np.zeros(m)
        lam[W] = np.linalg.solve(M.T, -np.eye(K)[-1])[: K - r]
        np.testing.assert_allclose(np.asarray(v.lam)[:, j], lam, rtol=0, atol=1e-10 * np.abs(lam).max())


def test_crossover_vertex_grows_its_working_set_past_a_redundant_row():
    """A degenerate planted vertex: 11 rows at zero slack where 10 determine it (two contacts with
    4 rows over 3 unknowns, each a row that fixes ``d``, consistent with each other). The 10 least
    slacks at ``z0`` are made to hold both rows that fix ``d`` (contact 2's third row is lifted
    1e-5 N, asserted): one of them adds no equation, so ``_crossover.vertex`` leaves it out and
    takes the 11th row instead (``WORKING_ROUNDS``). Without that round the working rows leave a
    direction free and the answer is ``z0``'s projection (measured 2.5e-6 off). Reference: the planted ``z*``;
    1e-10 as above."""
    rows, z_star, z0, v = _planted_vertex((4, 4, 3, 0, 0), extra=1, lift=(2, 2))
    B, _ = dense_kkt(rows)
    s0 = np.einsum("mkb,kb->mb", B, z0) + np.asarray(rows.offsets())
    n = 5
    lifted, fixers = 2 * n + 2, [3 * n + 0, 3 * n + 1]
    order = np.argsort(s0, axis=0)
    assert np.all(order[10] == lifted) and np.all(np.isin(fixers, order[:10]))
    assert np.asarray(v.solved).all()
    np.testing.assert_allclose(np.asarray(v.z), z_star, rtol=0, atol=1e-10)


@pytest.mark.full
def test_exact_block_mixed_model_scene_needs_its_degenerate_steps(monkeypatch):
    """Adhesive, capped Coulomb, microspine and tail contacts (four row counts): a degenerate
    optimum (a capped Coulomb foot's four pyramid faces meet in one point, so more rows are tight
    than the vertex needs, and its working rows' own multipliers can be negative). The crossover
    alone (re-solve switched off) certifies at least 95% of ``mixed_scene(64, seed=2)`` (all 64
    measured), every certified margin HiGHS's; without the working set's growth
    (``WORKING_ROUNDS = 0``) and the purified multipliers at most half (12.5% measured): those
    steps are what certify these points."""
    monkeypatch.setattr(_schedule, "_resolve_flagged", lambda sol, *args: sol)
    scene = mixed_scene(64, seed=2)

    def solve():
        return jax.jit(lambda s: _schedule.solve_scene_unchecked(s, EXACT_BLOCK, jnp.float64))(scene)

    _check_exact_against_highs(scene, solve(), share=0.95)
    with monkeypatch.context() as m:
        m.setattr(_crossover, "WORKING_ROUNDS", 0)
        m.setattr(_crossover, "purify", lambda rows, v, lam0: v)
        bare = solve()
    assert np.asarray(bare.converged).mean() <= 0.5
    _check_exact_against_highs(scene, bare, share=0.0)


def test_exact_block_refuses_a_hard_row_before_any_solve():
    scene = sc.from_robot(gj.stickybot(tail_formulation="support"), ADH, 90.0, np.zeros(4))
    with pytest.raises(ValueError, match="form 'block' in exact mode needs every row a margin row"):
        gj.solve_scene(scene, settings=EXACT_BLOCK)


@pytest.mark.full
@pytest.mark.parametrize("n", [32, 64])
def test_exact_block_crossover_against_highs_at_scale(n):
    # Measured on these 64 points: the crossover alone certifies 98.4% (32 feet) and 96.9% (64);
    # the simplex re-solve brings 32 feet to all, and at 64 feet its own pivot cap (K + max_iter)
    # leaves those two flagged. Every certified point is HiGHS's optimum.
    scene = ring_scene(n, 64, seed=9)
    _check_exact_against_highs(scene, gj.solve_scene(scene, settings=EXACT_BLOCK), share=0.95)


@pytest.mark.full
def test_exact_block_gradient_is_the_nullspace_forms():
    """The envelope gradient of d* (the vertex's multipliers, the block form's Lagrangian) w.r.t.
    the scene's mass and gravity equals the nullspace form's exact gradient: the same optimum's
    multipliers (a nondegenerate vertex's are unique), to 1e-7 relative."""
    scene = ring_scene(16, 8, seed=10)

    def total(mass, gravity, settings):
        return jnp.nansum(gj.solve_scene(scene.replace(mass=mass, gravity=gravity), settings=settings).margin)

    args = (jnp.asarray(scene.mass), jnp.asarray(scene.gravity))
    grad = jax.jit(jax.grad(total, argnums=(0, 1)), static_argnums=2)
    a = grad(*args, EXACT_BLOCK)
    b = grad(*args, gj.BarrierSettings.exact())
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-7, atol=1e-9)
