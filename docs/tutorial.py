# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Tutorial: your own climber, from one margin to a design study
#
# This page is a [jupytext](https://jupytext.readthedocs.io) percent script: the test suite
# executes it (`tests/test_tutorial.py`) and so does the docs build, so every number below was
# computed by the code above it. Units: N, m, kg; angles in degrees. The body frame is X lateral,
# Y fore-aft (up the slope), Z the surface normal ([the model](model.md)).

# %%
import jax

jax.config.update("jax_enable_x64", True)  # float64 (the library never flips this switch itself)
import matplotlib.pyplot as plt
import numpy as np

import gecko_jax as gj
from gecko_jax.analyses import gait
from gecko_jax.model.robot import AngleMap
from gecko_jax.workflows import sweeps

# %% [markdown]
# ## 1. Describe a robot
#
# A robot is its foot positions (body frame, m, relative to the centre of mass), its mass and
# an optional tail contact. This one is lighter than StickyBot (0.30 kg) with a wide front
# stance and a shorter tail (a point contact 0.35 m behind the COM). Each foot is a
# directional dry adhesive (the paper's Eq. 1): friction `mu`, adhesion angle `alpha*` and
# tangential cap `F_max`.

# %%
robot = gj.Robot(
    # Listed around the body as StickyBot's are (+x front, -x front, -x rear, +x rear):
    # the trot's diagonal pairs and the mirrored AngleMap below assume this order.
    foot_positions=[[0.07, 0.10, -0.015], [-0.07, 0.10, -0.015], [-0.06, -0.10, -0.015], [0.06, -0.10, -0.015]],
    mass=0.30,
    tail_position=[0.0, -0.35, -0.015],
)
foot = gj.DirectionalAdhesion(mu=1.0, alpha_deg=25.0, f_max=3.0)

# %% [markdown]
# ## 2. Its margin at a pose
#
# The stability margin is the largest disturbance force (N) that every contact resists, with the
# internal forces chosen best. On a vertical wall (incline 90 deg) with the front feet turned
# by 20 deg (mirrored) and the rear feet turned round (180 deg, "reversed"):

# %%
angles = gj.stickybot_angles(front_deg=20.0, rear_deg=180.0)  # mirrored: (-20, 20, 180, -180) deg about Z
sol = gj.solve_margin(robot, foot, 90.0, angles)
print(f"margin {float(sol.margin):.4f} N, certified bracket [{float(sol.lower):.4f}, {float(sol.upper):.4f}] N")
print(f"converged: {bool(sol.converged)}, HiGHS: {gj.lp_margin(robot, foot, 90.0, angles):.4f} N")

# %% [markdown]
# The smoothed margin lies within the gap bound `m/t` below the exact LP optimum, and the bracket
# `lower <= d* <= upper` holds whatever happens. Gradients come for free:

# %%
g = jax.grad(lambda r: gj.margin(r, foot, 90.0, angles))(robot)
print("d margin / d foot positions (N/m):\n", np.round(np.asarray(g.foot_positions), 3))

# %% [markdown]
# ## 3. A grid and its plot
#
# `sweeps.grid` evaluates the margin over the outer product of named axes, here the incline and
# the rear feet's angle (the `AngleMap` maps the degrees of freedom `front` and `rear` onto the
# four feet, mirrored). What to compute is a `GridSpec`, checked when it is built; how to run it
# (settings, precision, chunks, devices, progress bar) is `RunOptions`. The result is a labeled
# `xarray.Dataset`.

# %%
quiet = sweeps.RunOptions(progress=False)
spec = sweeps.GridSpec(
    robot,
    foot,
    {"incline_deg": np.arange(0.0, 181.0, 5.0), "rear": [0.0, 180.0]},
    angle_map=AngleMap.stickybot(),
)
res = sweeps.grid(spec, quiet)
print(res["margin"].dims, res["margin"].shape, "flagged:", sweeps.n_flagged(res))
fig, ax = plt.subplots(figsize=(6, 3.5))
for k, label in enumerate(["rear aligned (0 deg)", "rear reversed (180 deg)"]):
    ax.plot(res["incline_deg"], res["margin"][:, k], label=label)
ax.axhline(0.0, color="k", lw=0.8)
ax.set(xlabel="incline (deg)", ylabel="margin (N)", title="margin against incline")
ax.legend()
plt.show()

# %% [markdown]
# ## 4. A support region
#
# Move the centre of mass over the fixed contacts (`com_dx`, `com_dy`, m) and keep the positions
# where the margin stays positive: on the wall, the region of safe COM positions.

# %%
dx = np.linspace(-0.4, 0.4, 33)
dy = np.linspace(-0.5, 0.5, 41)
pose = {"com_dx": dx, "com_dy": dy, "front": [20.0], "rear": [180.0]}  # the pose of section 2
reg = sweeps.grid(sweeps.GridSpec(robot, foot, pose, angle_map=AngleMap.stickybot(), incline_deg=90.0), quiet)
region = reg["margin"].values[:, :, 0, 0]
area = float((region > 0).sum()) * (dx[1] - dx[0]) * (dy[1] - dy[0])
print(f"COM positions with a positive margin: {area * 1e4:.0f} cm^2 (grid cells of {(dx[1] - dx[0]) * 100:.1f} cm)")
fig, ax = plt.subplots(figsize=(4.5, 5))
m = ax.contourf(dx, dy, region.T, levels=12, cmap="viridis")
ax.contour(dx, dy, region.T, levels=[0.0], colors="r")
ax.plot(*np.asarray(robot.foot_positions)[:, :2].T, "ks")
ax.set(xlabel="COM x (m)", ylabel="COM y (m)", title="margin over COM offsets, wall", aspect="equal")
fig.colorbar(m, label="margin (N)")
plt.show()

# %% [markdown]
# The red line is the region's boundary (margin 0); the squares are the feet. A grid is only as
# fine as its cells; the margin LP is linear in the COM, so the true region is a convex polygon.
#
# ## 5. A climbing step
#
# A trot (diagonal pairs: feet 2 and 4, then 1 and 3) with preload, release and swing, and the
# body's inertia, the feet at 0 deg; the margin at every sample, contact forces chosen for the
# largest margin.

# %%
step = gait.trot_step(robot, stride_hz=0.5, stride_length=0.10, preload=0.3)
mm = gait.max_margin(robot, foot, step)  # two diagonal feet and the tail carry the body mid-stride
print(f"{len(step.t)} samples, worst margin {float(np.min(mm.margin)):.3f} N, all solved: {bool(np.all(mm.converged))}")
fig, ax = plt.subplots(figsize=(6, 3))
ax.plot(np.asarray(step.t), np.asarray(mm.margin))
ax.set(xlabel="time (s)", ylabel="margin (N)", title="margin through one stride")
plt.show()

# %% [markdown]
# ## 6. A short design study
#
# Start from the robot above and let Adam move its feet (mirrored pairs, inside a 0.20 x 0.32 m
# envelope, at least 5 cm apart), its tail along the body axis, alpha* (15-25 deg) and one
# (front, rear) angle pair per task, for the soft-min of the smoothed margins over two tasks: the
# wall and a 45 deg overhang. Every reported margin is re-checked with HiGHS.

# %%
import jax.numpy as jnp

from gecko_jax.analyses import design

space = design.DesignSpace(inclines_deg=(90.0, 135.0), body_height=0.015, mass=0.30)
feet = np.asarray(robot.foot_positions)
# The free feet of a mirrored layout are feet 1 and 4; the others are their mirror images.
start = design.Design(
    xy=jnp.asarray(feet[[0, 3], :2]), angles=jnp.zeros((2, 2)), alpha=jnp.asarray(25.0), tail_y=jnp.asarray(-0.35)
)
# Each task's (front, rear) angle pair starts at its best on a 15 deg grid (one batched solve).
pair, _, _ = design.grid_angles(space, start, grid_step=15.0)
start = design.Design(start.xy, jnp.asarray(pair), start.alpha, start.tail_y)
best, log = design.optimize(space, start, steps=20, learning_rate=0.01, log_every=10)
before, after = design.exact_margins(space, start), design.exact_margins(space, best)
print("exact margins at (90, 135) deg, N: start", np.round(before, 3), " optimized", np.round(after, 3))
print("feet (x, y), m:\n", np.round(np.asarray(design.full_feet(space, best.xy))[:, :2], 3))
print(f"tail at y = {float(best.tail_y):.3f} m, alpha* = {float(best.alpha):.1f} deg")
