"""Contact models: limit surfaces ``A f >= p`` in a contact's own frame.

Contact frame: columns L, T, N of the contact's rotation (body frame), N the
outward surface normal at the contact. For a foot on StickyBot's plane,
L = (cos phi, sin phi, 0), T = (-sin phi, cos phi, 0), N = Z of the body
frame. A force f = (F_L, F_T, F_N) (N) of the surface on the robot is
admissible when every row of ``A f >= p`` holds. F_N > 0 is compression;
for the adhesive and microspine models F_T > 0 is the loading (preferred)
direction.

Any object with a ``rows()`` method returning ``(A, p)`` -- ``A`` of shape
``(k, 3)`` and ``p`` of shape ``(k,)``, in the contact frame -- is a contact
limit and can be passed to :func:`gecko_jax.margin`, :func:`gecko_jax.lp_margin`
and :func:`gecko_jax.model.scene.contact`. A ``rows`` that takes an array module
``xp`` (``rows(xp=numpy)``, as every model here does) lets a call on concrete
values compute the rows on the host, compiling nothing. A model may also define
``force_basis() -> (3, q)`` (the force it can carry, contact frame; default
all three components) and a ``model`` name (the scene files' ``model`` field).

Models and the source of their shape:

* :class:`DirectionalAdhesion`: Eq. 1 of Santos et al. (the paper's Fig. 3 fit);
* :class:`PreloadAdhesion`: Eq. 1 with alpha* set by the attachment preload (the paper's Fig. 3);
* :class:`Coulomb`: a linearized Coulomb friction cone (inscribed pyramid)
  with the unilateral normal;
* :class:`Unilateral`: a frictionless point that can only push (StickyBot's tail);
* :class:`Microspine`: a spine toe after Asbeck et al. (2006);
* :class:`PolyhedralLimit`: any convex polyhedron (e.g. a measured surface).
"""

from __future__ import annotations

import dataclasses
import functools
import inspect

import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer

from .._typing import Leaf
from ..numerics.pytree import as_leaf, pytree_dataclass

# The models in the order of the list above, then the helpers that take any model.
__all__ = [
    "DirectionalAdhesion",
    "PreloadAdhesion",
    "Coulomb",
    "Unilateral",
    "Microspine",
    "PolyhedralLimit",
    "model_name",
    "limit_rows",
]


@pytree_dataclass
class DirectionalAdhesion:
    """The linearized directional-adhesion limit surface of Eq. 1.

    Rows, in the foot frame::

        F_T + mu F_N                      >= 0
        F_N + F_T tan(alpha*) - F_L / mu  >= 0
        F_N + F_T tan(alpha*) + F_L / mu  >= 0
        F_max - F_T                       >= 0

    and, if ``fn_max`` is set, ``fn_max - F_N >= 0``.

    Attributes:
        mu: friction coefficient in the lateral and negative tangential
            directions, > 0 (dimensionless).
        alpha_deg: adhesion angle alpha*, degrees, in (0, 90).
        f_max: maximum tangential force, N, > 0.
        fn_max: optional largest compressive normal force, N, > 0 (None: no
            row, the paper's model). NOTE: not in the paper; contacts that can
            squeeze each other (an inside corner, a pole) need it, or the
            smoothed margin is unbounded (the barrier grows along the squeeze).
    """

    mu: Leaf
    alpha_deg: Leaf
    f_max: Leaf
    fn_max: Leaf | None = None

    model = "directional_adhesion"

    def __post_init__(self):
        for name in ("mu", "alpha_deg", "f_max", "fn_max"):
            object.__setattr__(self, name, as_leaf(getattr(self, name)))

    def rows(self, xp=jnp):
        """Return ``(A, p)``: ``A`` is ``(4, 3)`` (5 with ``fn_max``) over (F_L, F_T, F_N), ``p`` likewise."""
        mu = xp.asarray(self.mu)
        ta = xp.tan(xp.deg2rad(xp.asarray(self.alpha_deg)))
        fmax = xp.asarray(self.f_max)
        zero = xp.zeros_like(mu * ta * fmax)
        one = zero + 1.0
        A = xp.stack(
            [
                xp.stack([zero, one, mu + zero]),
                xp.stack([-1.0 / mu + zero, ta + zero, one]),
                xp.stack([1.0 / mu + zero, ta + zero, one]),
                xp.stack([zero, -one, zero]),
            ]
        )
        p = xp.stack([zero, zero, zero, -fmax + zero])
        if self.fn_max is not None:
            A = xp.concatenate([A, xp.stack([zero, zero, -one])[None]])
            p = xp.concatenate([p, (-xp.asarray(self.fn_max) + zero)[None]])
        return A, p

    def replace(self, **changes) -> DirectionalAdhesion:
        return dataclasses.replace(self, **changes)


@pytree_dataclass
class PolyhedralLimit:
    """A general convex polyhedral limit surface ``A f >= p`` in the foot frame.

    Attributes:
        A: ``(rows, 3)`` array over (F_L, F_T, F_N); no zero rows.
        p: ``(rows,)`` array, N.

    The margin is well defined only if the admissible set, combined with the
    equilibrium, bounds the margin; Eq. 1 does. A surface that contains the
    origin strictly (``p < 0``) or on its boundary is the physical case.
    """

    A: Leaf
    p: Leaf

    model = "polyhedral"

    def __post_init__(self):
        object.__setattr__(self, "A", as_leaf(self.A))
        object.__setattr__(self, "p", as_leaf(self.p))

    def rows(self, xp=jnp):
        return xp.asarray(self.A), xp.asarray(self.p)

    @classmethod
    def from_adhesion(cls, adhesion: DirectionalAdhesion) -> PolyhedralLimit:
        A, p = adhesion.rows()
        return cls(np.asarray(A), np.asarray(p))


def model_name(limit) -> str:
    """The scene files' ``model`` name of a limit (``polyhedral`` for any object without one)."""
    return str(getattr(limit, "model", "polyhedral"))


@jax.jit
def _rows_jit(limit):
    return limit.rows()


@functools.cache
def _takes_xp(cls) -> bool:
    try:
        return "xp" in inspect.signature(cls.rows).parameters
    except (AttributeError, TypeError, ValueError):
        return False


def limit_rows(limit):
    """``limit.rows()``, computed on the host where the limit's leaves are concrete.

    Called eagerly, ``rows()`` compiles each of its jnp operations on its own
    in a fresh process (a dozen per model). A model whose
    ``rows`` takes ``xp`` (every model here) computes them in numpy instead
    (``rows(xp=numpy)``: nothing compiles); any other pytree of concrete arrays
    takes one jitted call per model and shape. Tracers, and a limit that is not
    a registered pytree, call ``rows()`` as it is.
    """
    leaves = jax.tree_util.tree_leaves(limit)
    if leaves == [limit] or any(isinstance(x, Tracer) for x in leaves):
        return limit.rows()
    if _takes_xp(type(limit)):
        return limit.rows(xp=np)
    rows = _rows_jit(limit)
    if not any(isinstance(x, Tracer) for x in rows):
        return rows
    # Inside an outer trace the call was staged: concrete values all the same. Not the first
    # choice, because compile-time evaluation runs rows()'s constant operations one by one.
    with jax.ensure_compile_time_eval():
        return _rows_jit(limit)


def _check_positive(owner, **values):
    for name, v in values.items():
        if isinstance(v, Tracer):
            continue
        a = np.asarray(v, dtype=float)
        if a.shape != () or not np.isfinite(a) or not a > 0:
            raise ValueError(f"{owner}.{name} must be a finite scalar > 0; got {v!r}")


@pytree_dataclass(meta=("facets",))
class Coulomb:
    """Coulomb friction, linearized as an inscribed pyramid of ``facets`` faces, plus ``F_N >= 0``.

    Rows, in the contact frame, for ``theta_j = 2 pi j / facets``::

        mu cos(pi / facets) F_N - cos(theta_j) F_L - sin(theta_j) F_T >= 0
        F_N                                                          >= 0
        fn_max - F_N                                                 >= 0   (if fn_max is set)

    The pyramid is inscribed in the cone ``|(F_L, F_T)| <= mu F_N`` (every
    admissible force is admissible for the true cone: conservative). Its
    faces have normals at ``theta_j`` in the tangent plane, so ``facets = 4``
    gives the faces ``|F_L|, |F_T| <= mu F_N / sqrt(2)`` rotated by 0 deg:
    the first face faces +L.

    NOTE: without ``fn_max`` two contacts that can squeeze each other (an
    inside corner, a pole) have an unbounded margin: the normal cap stands in
    for the leg's strength, as the paper's F_max does for the adhesive feet.

    Attributes:
        mu: friction coefficient, > 0.
        facets: number of pyramid faces, >= 4 (static).
        fn_max: largest normal (compressive) force, N, > 0, or None (no cap).
    """

    mu: Leaf
    facets: int = 4
    fn_max: Leaf | None = None

    model = "coulomb"

    def __post_init__(self):
        object.__setattr__(self, "mu", as_leaf(self.mu))
        object.__setattr__(self, "fn_max", as_leaf(self.fn_max))
        if not isinstance(self.facets, (int, np.integer)) or self.facets < 4:
            raise ValueError(f"Coulomb.facets must be an integer >= 4; got {self.facets!r}")
        _check_positive("Coulomb", mu=self.mu)
        if self.fn_max is not None:
            _check_positive("Coulomb", fn_max=self.fn_max)

    def rows(self, xp=jnp):
        k = int(self.facets)
        mu = xp.asarray(self.mu)
        th = 2.0 * np.pi * np.arange(k) / k
        one = xp.ones_like(mu)
        faces = xp.stack([xp.stack([-np.cos(t) * one, -np.sin(t) * one, mu * np.cos(np.pi / k)]) for t in th])
        A = [faces, xp.stack([0.0 * one, 0.0 * one, one])[None]]
        p = [xp.zeros(k, faces.dtype), xp.zeros(1, faces.dtype)]
        if self.fn_max is not None:
            A.append(xp.stack([0.0 * one, 0.0 * one, -one])[None])
            p.append(-xp.asarray(self.fn_max, faces.dtype)[None])
        return xp.concatenate(A), xp.concatenate(p)


@pytree_dataclass
class Unilateral:
    """A frictionless point that can only push: ``F_N >= 0`` (and ``F_N <= fn_max`` if set).

    It carries the normal force alone (``force_basis`` is N), as StickyBot's
    tail does (docs/model.md's tail row).

    Attributes:
        fn_max: largest normal force, N, > 0, or None.
    """

    fn_max: Leaf | None = None

    model = "unilateral"

    def __post_init__(self):
        object.__setattr__(self, "fn_max", as_leaf(self.fn_max))
        if self.fn_max is not None:
            _check_positive("Unilateral", fn_max=self.fn_max)

    def rows(self, xp=jnp):
        A = np.array([[0.0, 0.0, 1.0]])
        p = np.zeros(1)
        if self.fn_max is None:
            return xp.asarray(A), xp.asarray(p)
        fn = xp.asarray(self.fn_max)
        return xp.asarray([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]), xp.stack([0.0 * fn, -fn])

    def force_basis(self):
        return np.array([[0.0], [0.0], [1.0]])


@pytree_dataclass
class Microspine:
    """A microspine toe: it holds load only when pulled along its loading direction T.

    Model after Asbeck, Kim, Cutkosky, Provancher and Lanzetta, "Scaling hard
    vertical surfaces with compliant microspine arrays", IJRR 25(12), 2006:
    a spine catches an asperity and holds a force that points along its
    loading direction, within a cone about it, up to the load at which the
    spine or asperity fails; pushed back (F_T < 0) it slides off and carries
    nothing. Pressing into the surface is an ordinary contact. Rows, in the
    contact frame::

        F_T                          >= 0    engaged only when pulled
        F_T tan(beta) + F_N          >= 0    pull-off within beta of the surface
        F_T tan(gamma) - F_L         >= 0    lateral cone half-angle gamma
        F_T tan(gamma) + F_L         >= 0
        f_max - F_T                  >= 0    the toe's largest load
        fn_max - F_N                 >= 0    (if fn_max is set) the leg's push

    NOTE: Asbeck et al. report each spine's holding force against the angle of
    the load to the wall (their Sec. 3), with engagement lost beyond about
    15-20 deg away from the wall; the defaults (beta = 15 deg, gamma = 20
    deg, f_max = 3 N per toe, as the paper's F_max) are assumptions in that
    range, not a fit to their data.

    Attributes:
        beta_deg: largest pull-off angle of the load from the surface, deg, in (0, 90).
        gamma_deg: lateral half-angle of the load cone, deg, in (0, 90).
        f_max: largest load along T, N, > 0.
        fn_max: largest compressive normal force, N, or None.
    """

    beta_deg: Leaf = 15.0
    gamma_deg: Leaf = 20.0
    f_max: Leaf = 3.0
    fn_max: Leaf | None = None

    model = "microspine"

    def __post_init__(self):
        for name in ("beta_deg", "gamma_deg", "f_max", "fn_max"):
            object.__setattr__(self, name, as_leaf(getattr(self, name)))
        _check_positive("Microspine", f_max=self.f_max)
        for name in ("beta_deg", "gamma_deg"):
            v = getattr(self, name)
            if not isinstance(v, Tracer) and not 0 < float(v) < 90:
                raise ValueError(f"Microspine.{name} must lie in the open interval (0, 90) degrees; got {float(v)}")
        if self.fn_max is not None:
            _check_positive("Microspine", fn_max=self.fn_max)

    def rows(self, xp=jnp):
        tb = xp.tan(xp.deg2rad(xp.asarray(self.beta_deg)))
        tg = xp.tan(xp.deg2rad(xp.asarray(self.gamma_deg)))
        fmax = xp.asarray(self.f_max)
        z = xp.zeros_like(tb * tg * fmax)
        o = z + 1.0
        A = [
            xp.stack([z, o, z]),
            xp.stack([z, tb + z, o]),
            xp.stack([-o, tg + z, z]),
            xp.stack([o, tg + z, z]),
            xp.stack([z, -o, z]),
        ]
        p = [z, z, z, z, -fmax + z]
        if self.fn_max is not None:
            A.append(xp.stack([z, z, -o]))
            p.append(-xp.asarray(self.fn_max) + z)
        return xp.stack(A), xp.stack(p)


@pytree_dataclass(
    meta=(
        "alpha_full_deg",
        "alpha_light_deg",
        "preload_light",
    )
)
class PreloadAdhesion:
    """Directional adhesion whose alpha* depends on the preload it was attached with.

    Fig. 3 of Santos et al.: the pull-off force grows with preload and
    saturates above about 1 N; StickyBot climbs with a light preload and
    alpha* about 15 deg (Sec. VI), against 25 deg fitted at full preload
    (700 um, Sec. II). The curve::

        alpha*(P) = alpha_full * (1 - exp(-P / P_c)),   P_c = -P_light / ln(1 - alpha_light / alpha_full)

    rises from 0 at no preload (no contact, no adhesion), passes
    ``alpha_light`` at ``preload_light`` and saturates at ``alpha_full``
    (95% at ``3 P_c``: 0.98 N with the defaults).

    NOTE: the paper gives the shape and the two end values only; the
    exponential between them, and the anchor of 15 deg at 0.3 N (the preload
    of our Fig. 11 step, which the paper pairs with 15 deg), are assumptions.
    ``mu`` and ``f_max`` do not depend on the preload here.

    Attributes:
        mu: friction coefficient, > 0. f_max: N, > 0.
        alpha_full_deg: saturated alpha*, deg, in (0, 90).
        alpha_light_deg: alpha* at ``preload_light``, deg, in (0, alpha_full_deg).
        preload_light: N, > 0.
    """

    mu: Leaf = 1.0
    f_max: Leaf = 3.0
    alpha_full_deg: float = 25.0
    alpha_light_deg: float = 15.0
    preload_light: float = 0.3

    def __post_init__(self):
        _check_positive("PreloadAdhesion", mu=self.mu, f_max=self.f_max, preload_light=self.preload_light)
        if not 0 < self.alpha_full_deg < 90:
            raise ValueError(f"PreloadAdhesion.alpha_full_deg must lie in (0, 90) deg; got {self.alpha_full_deg}")
        if not 0 < self.alpha_light_deg < self.alpha_full_deg:
            raise ValueError(
                f"PreloadAdhesion.alpha_light_deg must lie in (0, alpha_full_deg = "
                f"{self.alpha_full_deg}) deg; got {self.alpha_light_deg}"
            )

    @property
    def preload_scale(self) -> float:
        """``P_c``, N: the preload over which alpha* rises by 1 - 1/e of its range."""
        return -float(self.preload_light) / float(np.log1p(-self.alpha_light_deg / self.alpha_full_deg))

    def alpha_deg(self, preload):
        """alpha*(P), deg, for ``preload`` ``(...)`` N > 0 (differentiable)."""
        return self.alpha_full_deg * -jnp.expm1(-jnp.asarray(preload) / self.preload_scale)

    def at(self, preload) -> DirectionalAdhesion:
        """The Eq. 1 surface of a foot attached with ``preload`` N (a scalar, > 0)."""
        if not isinstance(preload, Tracer) and not float(preload) > 0:
            raise ValueError(f"preload must be > 0 N (a compression at touchdown); got {float(preload)}")
        return DirectionalAdhesion(self.mu, self.alpha_deg(preload), self.f_max)
