"""The LP engine: how a margin-shaped LP is solved, certified and differentiated.

The LP (docs/model.md)::

    d* = max_{C, d} d   s.t.  W C = b,   (a_i . C - p_i) / ||a_i|| >= d  for every row i

Two values can be asked of it (:class:`BarrierSettings`):

* the **smoothed margin** (default, ``t_final`` finite): the ``d`` of the
  log-barrier optimum ``argmax d + (1/t) sum_i log s_i`` with
  ``s_i = (a_i . C - p_i)/||a_i|| - d``; it is a smooth function of every
  input, ``d* - m/t <= d_t <= d*`` (``m`` rows, the gap bound), and
  ``jax.grad`` through it is exact (implicit differentiation of its
  optimality conditions, :func:`kkt_residual`);
* the **exact LP margin** (``t_final = inf``, :meth:`BarrierSettings.exact`):
  the same method driven to the LP optimum; its gradient is the
  envelope-theorem (dual) gradient of ``d*``.

Every point also gets a **certified bracket** ``lower <= d* <= upper``:
``lower`` is the margin of the primal point returned (it satisfies
equilibrium exactly and every row with slack ``>= lower``), ``upper`` the
objective of a dual-feasible point (nonnegative row multipliers that sum to
one and balance in the nullspace), so the bracket holds by weak duality, up to
floating-point rounding, whether or not the iteration converged.

Forward solve: equilibrium is held exactly by writing ``C = C_p + N lam``
(``N`` an orthonormal nullspace basis of ``W``, ``C_p`` its pseudo-inverse
solution, both from a rank-revealing SVD once per robot). In these
coordinates the problem is ``max d s.t. s = B z + c >= 0`` with ``z = (lam, d)``.
A Mehrotra predictor-corrector method runs on it with a centering target
floored at ``mu = 1/t_final`` (so it ends on the barrier optimum, not at the
LP vertex), each point stopping on its own test; a chunk's ``while_loop``
ends when all its points have stopped.

NOTE: the iteration is written batch-minor (every array ``(..., batch)``,
small dimensions unrolled in Python) rather than as a ``vmap`` of the
single-problem solve: on XLA's CPU backend that layout fuses the per-point
arithmetic into element-wise passes over the batch, which runs faster
(docs/solver.md, "Where an iteration goes"). The single problem is the batch of
one; ``vmap`` of the public functions still works (e.g. over robots).

Layout (each module private; this package's names are the seam the analyses use):

* :mod:`.settings` (public): :class:`BarrierSettings` (what is computed), :class:`Schedule` (how a
  batch runs), dtype and precision resolution;
* :mod:`.solution` (public): :class:`SceneSolution`, the solve's output pytree;
* ``_form``: the problem form: the compile key (:class:`Static`), rows in nullspace
  coordinates, equilibrium bases (built once per solve, cached on the host);
* ``_block``: the block form: the forces as unknowns, equilibrium as constraints, the
  Newton system solved contact by contact (``O(n)``; smoothed float64 from
  :data:`BLOCK_CONTACTS` contacts on, :attr:`BarrierSettings.form`);
* ``_linear``: the seam both forms implement for the interior point and certificate;
* ``_kernel``: dense kernels chosen by size, tolerances of each dtype;
* ``_interior``: the Mehrotra predictor-corrector iteration;
* ``_certificate``: the weak-duality bracket of any iterate;
* ``_chunk``: one chunk's solve with its implicit (smoothed) and envelope (exact) adjoint;
* ``_pool``: the refill pool that keeps every lane of a chunk busy;
* ``_simplex``: the exact LP by a batched primal simplex;
* ``_schedule``: chunks, warm-started runs, the batch driver;
* ``_compile``: compilation by size (latency and throughput programs);
* ``_mixed``: float32 solves re-solved in float64 where flagged;
* :mod:`.reference` (public): scipy's HiGHS, the reference every claim is tested against;
* :mod:`.barrier_qp` (public): the climbing step's barrier QP.
"""

from ._certificate import certificate
from ._compile import LATENCY_OPTIONS, jit_by_size, latency_jit, latency_options, solve_scene_compiled
from ._form import (
    BLOCK_CONTACTS,
    Static,
    basis_np,
    equilibrium_batched,
    form_of,
    host_basis,
    kkt_residual,
    scene_basis,
    static_of,
)
from ._interior import interior_point
from ._kernel import LATENCY_BATCH, exact_tol, feasibility_tol, is_small
from ._mixed import refine_indices, solve_mixed_unchecked
from ._pool import POOL_CHUNKS
from ._schedule import CHUNK_ELEMENTS, CHUNK_POINTS_ACCELERATOR, chunk_points, solve_scene_unchecked
from .settings import (
    FLOAT32_MAX_ITER,
    FORMS,
    METHODS,
    PRECISIONS,
    BarrierSettings,
    Schedule,
    check_precision,
    check_schedule,
    check_settings,
    resolve_dtype,
    resolve_schedule,
    resolve_settings,
)
from .solution import Certified, SceneSolution, Status

__all__ = [
    "BarrierSettings",
    "Schedule",
    "check_schedule",
    "resolve_schedule",
    "POOL_CHUNKS",
    "SceneSolution",
    "Certified",
    "Status",
    "METHODS",
    "FORMS",
    "BLOCK_CONTACTS",
    "form_of",
    "PRECISIONS",
    "FLOAT32_MAX_ITER",
    "check_settings",
    "check_precision",
    "resolve_settings",
    "resolve_dtype",
    "Static",
    "static_of",
    "kkt_residual",
    "basis_np",
    "host_basis",
    "scene_basis",
    "equilibrium_batched",
    "interior_point",
    "certificate",
    "exact_tol",
    "feasibility_tol",
    "is_small",
    "LATENCY_BATCH",
    "LATENCY_OPTIONS",
    "CHUNK_ELEMENTS",
    "CHUNK_POINTS_ACCELERATOR",
    "chunk_points",
    "solve_scene_unchecked",
    "solve_scene_compiled",
    "jit_by_size",
    "latency_jit",
    "latency_options",
    "solve_mixed_unchecked",
    "refine_indices",
]
