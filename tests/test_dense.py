"""The batch-minor dense kernel (gecko_jax.numerics.dense) against numpy's LAPACK, on random SPD,
near-singular and rank-deficient matrices, on the unrolled path and both loop paths; and the
shared implicit adjoint (gecko_jax.numerics.implicit) against jaxopt's root_vjp."""

import itertools

import jax.numpy as jnp
import numpy as np
import pytest

from gecko_jax.numerics import dense, implicit


def _spd(rng, K, nb, cond):
    """``(K, K, nb)`` SPD matrices with condition number ``cond`` (eigenvalues log-spaced)."""
    out = np.empty((K, K, nb))
    for b in range(nb):
        Q, _ = np.linalg.qr(rng.normal(size=(K, K)))
        lam = np.logspace(0, -np.log10(cond), K) * rng.uniform(0.1, 10)
        out[:, :, b] = (Q * lam) @ Q.T
    return out


def _factor_array(f, K, nb):
    """A factor's ``L`` as one ``(K, K, nb)`` array (the unrolled path keeps a list of lists)."""
    if isinstance(f.L, list):
        return np.array([[np.asarray(f.L[i][j]) if j <= i else np.zeros(nb) for j in range(K)] for i in range(K)])
    return np.asarray(f.L)


def _batch_minor(x):
    return np.moveaxis(x, -1, 0)


#: The factor's three paths: unrolled; the column loop carrying L^-1 (the latency path's
#: plain-sum solves); the column loop with substitution solves (past UNROLL_MAX, large batches),
#: in phases of at most dense.PHASE_COLUMNS columns (two from K = 8, three from K = 15).
PATHS = {
    "unrolled": dict(unroll=True),
    "loop-inverse": dict(unroll=False, inverse=True),
    "loop-substitution": dict(unroll=False, inverse=False),
}


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("K", [3, 7, 12, 15])
def test_cholesky_and_solve_match_numpy(K, path):
    rng = np.random.default_rng(K)
    nb = 16
    H = _spd(rng, K, nb, cond=1e6)
    g = rng.normal(size=(K, nb))
    f = dense.cholesky(jnp.asarray(H), **PATHS[path])
    x = np.asarray(dense.cho_solve(f, jnp.asarray(g)))
    x_np = np.stack([np.linalg.solve(H[:, :, b], g[:, b]) for b in range(nb)], 1)
    # Backward-stable solves: relative error <= a few eps * cond (cond 1e6): 1e-8 leaves 45x headroom.
    np.testing.assert_allclose(x, x_np, rtol=1e-8, atol=1e-8 * np.abs(x_np).max())
    # The leading block's solve (the certificate's size=K-1) with the same factor, against numpy.
    x_lead = np.asarray(dense.cho_solve(f, jnp.asarray(g[: K - 1]), size=K - 1))
    x_lead_np = np.stack([np.linalg.solve(H[: K - 1, : K - 1, b], g[: K - 1, b]) for b in range(nb)], 1)
    np.testing.assert_allclose(x_lead, x_lead_np, rtol=1e-8, atol=1e-8 * np.abs(x_lead_np).max())
    # The factor itself: L L^T = S H S with S = diag(H)^(-1/2), against numpy's Cholesky of S H S.
    L = _factor_array(f, K, nb)
    S = 1 / np.sqrt(np.einsum("iib->ib", H))
    for b in range(nb):
        L_np = np.linalg.cholesky(H[:, :, b] * S[:, b, None] * S[None, :, b])
        np.testing.assert_allclose(L[:, :, b], L_np, atol=1e-12 * 1e3)


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("K", [7, 15])
def test_cholesky_reads_the_lower_triangle_alone(path, K):
    # The solvers factor dense.gram's lower triangle (zeros above). Law: the factor and its
    # solves are those of the full symmetric matrix, bit for bit (no tolerance), on every path
    # (K = 15: the substitution path's three phases); garbage above the diagonal changes nothing either.
    rng = np.random.default_rng(12)
    nb = 16
    H = _spd(rng, K, nb, cond=1e6)
    g = jnp.asarray(rng.normal(size=(K, nb)))
    lower = np.tril(np.ones((K, K)))[:, :, None]
    solves = []
    for upper in (H, 0.0 * H, rng.normal(size=H.shape)):
        f = dense.cholesky(jnp.asarray(H * lower + upper * (1 - lower)), 1e-12, **PATHS[path])
        solves.append((_factor_array(f, K, nb), np.asarray(dense.cho_solve(f, g))))
    for L, x in solves[1:]:
        assert np.array_equal(L, solves[0][0]) and np.array_equal(x, solves[0][1])


@pytest.mark.parametrize("path", PATHS)
def test_regularization_goes_on_the_diagonal_and_the_loop_factor_carries_its_inverse(path):
    # Reference: numpy's Cholesky of S H S + reg I (reg = 1e-2, large enough that adding it
    # anywhere but the diagonal would show: the loop path once added it to every entry).
    # Tolerance: L's entries are O(1) and rounding is eps sqrt(cond) ~ 1e-13 at cond 1e6; 1e-9
    # as above. L^-1 L = I to eps ||L|| ||L^-1|| (||L^-1|| <= 1 / sqrt(reg) = 10): 1e-12.
    rng = np.random.default_rng(11)
    K, nb, reg = 7, 8, 1e-2
    H = _spd(rng, K, nb, cond=1e6)
    f = dense.cholesky(jnp.asarray(H), reg, **PATHS[path])
    L = _factor_array(f, K, nb)
    S = 1 / np.sqrt(np.einsum("iib->ib", H))
    for b in range(nb):
        L_np = np.linalg.cholesky(H[:, :, b] * S[:, b, None] * S[None, :, b] + reg * np.eye(K))
        np.testing.assert_allclose(L[:, :, b], L_np, atol=1e-9)
        if path == "loop-inverse":
            np.testing.assert_allclose(np.asarray(f.Linv)[:, :, b] @ L_np, np.eye(K), atol=1e-12)
    assert (f.Linv is None) == (path != "loop-inverse")


@pytest.mark.parametrize("K", [8, 14, 22])
def test_the_loop_factors_phases_cover_the_columns_and_equal_one_loop(K):
    # The substitution path's phases (dense._phases): contiguous, covering 0..K, at most
    # PHASE_COLUMNS wide. Its factor is the one loop's (the inverse path's) with the zero terms
    # of each column's sum dropped and the rest summed in another order: equal to rounding,
    # whose effect on a Cholesky factor's O(1) entries is at most about K eps cond(H)
    # (cond 1e4, K = 22: 4.9e-11): 1e-10.
    bounds = dense._phases(K, inverse=False)
    assert bounds[0] == 0 and bounds[-1] == K and len(bounds) > 2
    assert all(0 < b - a <= dense.PHASE_COLUMNS for a, b in itertools.pairwise(bounds))
    assert dense._phases(K, inverse=True) == [0, K]
    rng = np.random.default_rng(K)
    H = jnp.asarray(_spd(rng, K, 16, cond=1e4))
    phased = dense.cholesky(H, unroll=False, inverse=False)
    one = dense.cholesky(H, unroll=False, inverse=True)
    np.testing.assert_allclose(np.asarray(phased.L), np.asarray(one.L), rtol=0, atol=1e-10)
    assert np.array_equal(np.triu(np.ones((K, K)), 1)[:, :, None] * np.asarray(phased.L), np.zeros((K, K, 16)))


def test_unrolled_and_loop_paths_agree():
    rng = np.random.default_rng(5)
    H = jnp.asarray(_spd(rng, 8, 32, cond=1e8))
    g = jnp.asarray(rng.normal(size=(8, 32)))
    a = dense.spd_solve(H, g, unroll=True)
    # Same arithmetic in another order: agreement to rounding times cond (1e8): 1e-6 relative.
    for inverse in (True, False):
        b = dense.cho_solve(dense.cholesky(H, unroll=False, inverse=inverse), g)
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-6 * float(jnp.max(jnp.abs(a))))


def test_several_right_hand_sides_broadcast_against_one_factor():
    rng = np.random.default_rng(2)
    H = _spd(rng, 5, 1, cond=1e3)[:, :, 0]
    G = rng.normal(size=(5, 4))
    for kwargs in PATHS.values():
        X = np.asarray(dense.cho_solve(dense.cholesky(jnp.asarray(H), **kwargs), jnp.asarray(G)))
        np.testing.assert_allclose(X, np.linalg.solve(H, G), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("K", [4, 9])
def test_rank_deficient_direction_gets_a_zero_step(path, K):
    # A direction no row constrains (an exactly singular H): the floored pivot zeroes the
    # solution along it; on the range of H the solve is numpy's least-squares solution.
    # K = 9: the free (last) unknown in the substitution path's second phase.
    rng = np.random.default_rng(9)
    A = rng.normal(size=(K + 2, K))
    A[:, K - 1] = 0.0  # the last unknown appears in no row
    H = A.T @ A
    g = A.T @ rng.normal(size=K + 2)
    x = np.asarray(dense.cho_solve(dense.cholesky(jnp.asarray(H), **PATHS[path]), jnp.asarray(g)))
    assert np.all(np.isfinite(x)) and abs(x[K - 1]) < 1e-90
    np.testing.assert_allclose(x, np.linalg.lstsq(H, g, rcond=None)[0], rtol=1e-10, atol=1e-12)


def test_float32_accuracy_and_no_nan_when_near_singular():
    # cond 1e4: float32 solves agree with numpy (float64) to K eps cond ~ 1e-2 relative.
    # cond 1e9 is past float32's 1/eps: the floored pivots (1e-5) keep every solve finite.
    rng = np.random.default_rng(4)
    for cond, check in ((1e4, True), (1e9, False)):
        H = _spd(rng, 6, 64, cond=cond)
        g = rng.normal(size=(6, 64))
        x = np.asarray(dense.spd_solve(jnp.asarray(H, jnp.float32), jnp.asarray(g, jnp.float32)))
        assert x.dtype == np.float32 and np.all(np.isfinite(x))
        if check:
            x_np = np.stack([np.linalg.solve(H[:, :, b], g[:, b]) for b in range(64)], 1)
            err = np.abs(x - x_np).max(0) / np.abs(x_np).max(0)
            assert err.max() <= 6 * 1.2e-7 * cond, err.max()  # K eps cond; measured 3.9e-4 at cond 1e4


@pytest.mark.parametrize("shape", [(5, 3), (60, 4)])
def test_products_match_numpy(shape):
    # Both the unrolled folds (<= FOLD_MAX terms) and the plain sums (60 > 48 rows).
    rng = np.random.default_rng(1)
    m, K = shape
    B = rng.normal(size=(m, K, 7))
    z, w, D = rng.normal(size=(K, 7)), rng.normal(size=(m, 7)), rng.uniform(0.1, 2, (m, 7))
    C = rng.normal(size=(K, 3, 7))
    Bb, zb, wb, Db, Cb = (_batch_minor(v) for v in (B, z, w, D, C))
    tol = dict(rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(_batch_minor(np.asarray(dense.matvec(B, z))), np.einsum("bmk,bk->bm", Bb, zb), **tol)
    np.testing.assert_allclose(_batch_minor(np.asarray(dense.rmatvec(B, w))), np.einsum("bmk,bm->bk", Bb, wb), **tol)
    # gram: the lower triangle, exact zeros above it (cholesky reads the lower triangle alone).
    H = _batch_minor(np.asarray(dense.gram(B, D)))
    np.testing.assert_allclose(H, np.tril(np.einsum("bmk,bm,bml->bkl", Bb, Db, Bb)), **tol)
    assert np.all(np.triu(H, 1) == 0.0)
    np.testing.assert_allclose(_batch_minor(np.asarray(dense.matmul(B, C))), np.einsum("bmk,bkn->bmn", Bb, Cb), **tol)


@pytest.mark.parametrize("xp", [jnp, np], ids=["jax", "numpy"])
def test_leading_batch_product_matches_numpy_matmul(xp):
    # Reference: numpy's matmul. Tolerance 1e-13: the k <= 13 terms summed in another order.
    rng = np.random.default_rng(4)
    a, a_b = rng.normal(size=(17, 13)), rng.normal(size=(5, 4, 3))
    b, v, r = rng.normal(size=(13, 7)), rng.normal(size=13), rng.normal(size=(3, 3))
    tol = dict(rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(np.asarray(dense.product(xp.asarray(a), xp.asarray(b), xp)), a @ b, **tol)
    np.testing.assert_allclose(np.asarray(dense.product(xp.asarray(a), xp.asarray(v), xp)), a @ v, **tol)
    np.testing.assert_allclose(np.asarray(dense.product(xp.asarray(a_b), xp.asarray(r), xp)), a_b @ r, **tol)
    r_b = rng.normal(size=(5, 3, 2))  # leading axes of both operands broadcast
    np.testing.assert_allclose(np.asarray(dense.product(xp.asarray(a_b), xp.asarray(r_b), xp)), a_b @ r_b, **tol)
    if xp is np:  # the host checks' path stays in numpy (it compiles nothing)
        assert isinstance(dense.product(a, b, np), np.ndarray)


def test_root_vjp_matches_jaxopt():
    # y*(theta) solves y^3 + theta0 y - theta1 = 0 elementwise (theta0 > 0: one real root).
    jaxopt = pytest.importorskip("jaxopt")
    theta = (jnp.asarray([1.0, 2.0, 0.5]), jnp.asarray([0.3, -1.0, 2.0]))

    def F(y, th):
        return y**3 + th[0] * y - th[1]

    y = jnp.asarray([np.roots([1, 0, float(a), -float(b)]).real.max() for a, b in zip(*theta, strict=True)])
    for _ in range(30):  # polish the root to rounding
        y = y - F(y, theta) / (3 * y**2 + theta[0])
    ybar = jnp.asarray([1.0, -2.0, 0.7])
    ours = implicit.root_vjp(F, y, theta, ybar, lambda v: v / (3 * y**2 + theta[0]))
    theirs = jaxopt.implicit_diff.root_vjp(F, y, (theta,), ybar, solve=jaxopt.linear_solve.solve_normal_cg)[0]
    for a, b in zip(ours, theirs, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-8)
    # And against the closed form dy/dth0 = -y/(3y^2+th0), dy/dth1 = 1/(3y^2+th0).
    den = 3 * y**2 + theta[0]
    np.testing.assert_allclose(np.asarray(ours[0]), np.asarray(-ybar * y / den), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(ours[1]), np.asarray(ybar / den), rtol=1e-12)
