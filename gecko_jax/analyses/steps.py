"""What a climbing step is: its samples, each foot's contact mode, their checks, and the builders
(keyframes, schedules, StickyBot's trot). :mod:`.gait` solves a step's forces.

At each sample every foot is in one of four contact modes:

* ``SWING``: in the air; it carries no force and has no rows;
* ``STANCE``: attached; its force obeys its limit surface and its rows set the margin;
* ``PRELOAD``: attached and pressed on with a given compression: its normal
  force is held at ``preload`` N (F_N = +preload); its rows set the margin;
* ``RELEASE``: attached and being let go: its force is confined to
  ``release * P``, where ``P`` is its limit surface capped at
  ``F_N <= release_cap`` and ``release`` in [0, 1] shrinks it to the origin;
  at ``release = 0`` its force is exactly zero and the foot can lift.

:func:`trot_step` builds a trot (diagonal pairs alternating, StickyBot's
pattern, A-B-C-D as in Fig. 11) from preload, stride frequency, stride length
and duty factor.

NOTE: docs/model.md's body frame is right-handed with Y up-slope and Z out of the
surface, so X = Y x Z points to the robot's right: Table I's foot 2
(x = -0.08 m) is the front-left foot of Fig. 11 and foot 4 its diagonal
partner. The paper does not state StickyBot's gait; a trot of diagonal pairs
is assumed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from jax.typing import ArrayLike

from .._typing import Leaf
from ..model.robot import Robot
from ..model.validation import is_concrete
from ..numerics.pytree import pytree_dataclass

__all__ = [
    "SWING",
    "STANCE",
    "PRELOAD",
    "RELEASE",
    "MODE_NAMES",
    "Step",
    "check_step",
    "concatenate",
    "Keyframe",
    "schedule",
    "trot_keyframes",
    "com_motion",
    "trot_step",
]

SWING, STANCE, PRELOAD, RELEASE = 0, 1, 2, 3
MODE_NAMES = ("swing", "stance", "preload", "release")


@pytree_dataclass(meta=("labels",))
class Step:
    """A step as ``S`` samples; every array has the sample axis in front.

    Attributes:
        t: ``(S,)`` time, s.
        mode: ``(S, n_feet)`` contact mode of each foot (``SWING``, ``STANCE``,
            ``PRELOAD``, ``RELEASE``).
        preload: ``(S, n_feet)`` compression held by a ``PRELOAD`` foot, N (>= 0).
        release: ``(S, n_feet)`` release factor of a ``RELEASE`` foot, in [0, 1].
        foot_positions: ``(S, n_feet, 3)`` contact points, body frame, m.
        foot_angles_deg: ``(S, n_feet)`` foot angles about Z, degrees.
        incline_deg: ``(S,)`` incline, degrees, in [-180, 180].
        com_accel: ``(S, 3)`` the body's linear acceleration, body frame, m/s^2.
        release_cap: scalar, N (> 0): the compression cap of a releasing
            foot's bound (``F_N <= release * release_cap``).
        labels: ``S`` strings (static): "A", "B", ... at named instants, else "".
    """

    t: Leaf
    mode: Leaf
    preload: Leaf
    release: Leaf
    foot_positions: Leaf
    foot_angles_deg: Leaf
    incline_deg: Leaf
    com_accel: Leaf
    release_cap: Leaf = 1.0
    labels: tuple[str, ...] = ()

    @property
    def n_samples(self) -> int:
        return int(np.shape(self.t)[0])

    @property
    def n_feet(self) -> int:
        return int(np.shape(self.mode)[-1])

    def replace(self, **changes) -> Step:
        return dataclasses.replace(self, **changes)

    def take(self, index) -> Step:
        """The samples at ``index`` (ints, in that order), labels included."""
        idx = np.atleast_1d(np.asarray(index, int))
        arrays = {k: np.asarray(getattr(self, k))[idx] for k in _SAMPLE_FIELDS}
        labels = tuple(self.labels[i] for i in idx) if self.labels else ()
        return self.replace(labels=labels, **arrays)

    def attached(self):
        """``(S, n_feet)`` bool: the foot touches the surface (any mode but ``SWING``)."""
        return np.asarray(self.mode) != SWING


_SAMPLE_FIELDS = ("t", "mode", "preload", "release", "foot_positions", "foot_angles_deg", "incline_deg", "com_accel")


def check_step(robot: Robot, step: Step, lateral_internal: bool = True, floor=None) -> None:
    """Raise ``ValueError`` (naming the field) for a step the solves cannot take; concrete inputs only."""

    if not isinstance(step, Step):
        raise TypeError(f"step must be a gecko_jax.analyses.gait.Step; got {type(step).__name__}")
    if not is_concrete(step, floor):
        return
    t = np.asarray(step.t, float)
    S = t.shape[0] if t.ndim == 1 else -1
    n = robot.n_feet
    shapes = dict(
        t=(S,),
        mode=(S, n),
        preload=(S, n),
        release=(S, n),
        foot_positions=(S, n, 3),
        foot_angles_deg=(S, n),
        incline_deg=(S,),
        com_accel=(S, 3),
    )
    if S < 1:
        raise ValueError(f"Step.t must have shape (samples >= 1,) in s; got shape {t.shape}")
    for name, shape in shapes.items():
        v = np.asarray(getattr(step, name))
        if v.shape != shape:
            raise ValueError(f"Step.{name} must have shape {shape} (samples {S}, feet {n}); got {v.shape}")
        if name != "mode" and not np.all(np.isfinite(v.astype(float))):
            raise ValueError(f"Step.{name} must be finite (no NaN or inf)")
    mode = np.asarray(step.mode)
    if not np.issubdtype(mode.dtype, np.integer) or mode.min() < 0 or mode.max() > 3:
        raise ValueError("Step.mode must hold integers 0 (SWING), 1 (STANCE), 2 (PRELOAD) or 3 (RELEASE)")
    rel = np.asarray(step.release, float)
    if rel.min() < 0 or rel.max() > 1:
        raise ValueError(f"Step.release must lie in [0, 1]; got values in [{rel.min():g}, {rel.max():g}]")
    pre = np.asarray(step.preload, float)
    if np.any(pre[mode == PRELOAD] < 0):
        raise ValueError("Step.preload must be >= 0 N (a compression) where mode is PRELOAD")
    cap = np.asarray(step.release_cap, float)
    if cap.shape != () or not cap > 0 or not np.isfinite(cap):
        raise ValueError(f"Step.release_cap must be a finite scalar > 0 N; got {cap}")
    inc = np.asarray(step.incline_deg, float)
    if inc.min() < -180 or inc.max() > 180:
        raise ValueError(
            f"Step.incline_deg must lie in [-180, 180] degrees; got values in [{inc.min():g}, {inc.max():g}]"
        )
    acc = np.asarray(step.com_accel, float)
    if not lateral_internal and np.any(acc[:, 0] != 0):
        i = int(np.nonzero(acc[:, 0] != 0)[0][0])
        raise ValueError(
            f"Step.com_accel[{i}, 0] = {acc[i, 0]:g} m/s^2: with fore-aft-only actuation no contact can push "
            f"laterally, so the lateral (x) acceleration must be 0"
        )
    if floor is not None:
        f = np.asarray(floor, float)
        if not np.all(np.isfinite(f)):
            raise ValueError("floor must be finite (N)")
    holding = (mode == STANCE) | (mode == PRELOAD)
    if robot.tail_position is None and not np.all(holding.any(1)):
        i = int(np.nonzero(~holding.any(1))[0][0])
        raise ValueError(
            f"Step sample {i} (t = {t[i]:g} s) has no holding contact (a STANCE or PRELOAD foot, or a tail): "
            f"its margin is undefined"
        )
    # The contacts that carry force must balance any load: the equilibrium
    # matrix restricted to them has full row rank (then the active equalities
    # of the solve are independent).
    q = 3 if lateral_internal else 2
    fp = np.asarray(step.foot_positions, float)
    cols = []
    for j in range(n):
        r = fp[:, j]
        skew = np.zeros((S, 3, 3))
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
        skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = r[:, 2], -r[:, 1], r[:, 0]
        block = np.concatenate([np.broadcast_to(np.eye(3), (S, 3, 3)), skew], 1)[:, :, 3 - q :]
        zero = (mode[:, j] == SWING) | ((mode[:, j] == RELEASE) & (rel[:, j] <= 0))
        cols.append(block * ~zero[:, None, None])
    if robot.tail_position is not None:
        tp = np.asarray(robot.tail_position, float)
        cols.append(np.broadcast_to(np.array([0, 0, 1, tp[1], -tp[0], 0.0])[:, None], (S, 6, 1)))
    W = np.concatenate(cols, 2)
    W = W if lateral_internal else W[:, 1:]
    sv = np.linalg.svd(W, compute_uv=False)
    rank = np.sum(sv > sv[:, :1] * max(W.shape[1:]) * 1e-10, axis=1)
    bad = np.nonzero(rank < W.shape[1])[0]
    if bad.size:
        i = int(bad[0])
        names = [f"foot {j + 1}: {MODE_NAMES[mode[i, j]]}" for j in range(n)]
        raise ValueError(
            f"Step sample {i} (t = {t[i]:g} s): the contacts that can carry force ({', '.join(names)}"
            f"{', tail' if robot.tail_position is not None else ''}) give a singular layout: the equilibrium "
            f"matrix restricted to them has rank {int(rank[i])} < {W.shape[1]}, so some load cannot be balanced. "
            f"Accepted: contacts carrying force that are not all on one line (fore-aft mode: enough of them "
            f"for the five balance equations)"
        )


def concatenate(steps: Sequence[Step]) -> Step:
    """One step holding the samples of ``steps`` in order (they share ``release_cap``)."""
    cat = {k: np.concatenate([np.asarray(getattr(s, k)) for s in steps]) for k in _SAMPLE_FIELDS}
    labels = sum((tuple(s.labels) if s.labels else ("",) * s.n_samples for s in steps), ())
    return Step(**cat, release_cap=steps[0].release_cap, labels=labels)


@dataclasses.dataclass(frozen=True)
class Keyframe:
    """Contact state at one instant.

    Between two keyframes with the same modes, ``preload`` and ``release``
    interpolate linearly; a change of mode is an event: two keyframes at the
    same time (the state just before, then just after).

    Attributes:
        t: s. mode: ``(n_feet,)`` ints. preload: ``(n_feet,)`` N.
        release: ``(n_feet,)`` in [0, 1]. label: a name ("A", ...) or "".
    """

    t: float
    mode: tuple[int, ...]
    preload: tuple[float, ...]
    release: tuple[float, ...]
    label: str = ""


def schedule(keyframes: Sequence[Keyframe], samples_per_phase: int = 8):
    """Sample a keyframe sequence: every keyframe once, plus interior points.

    Returns ``(t (S,), mode (S, n), preload (S, n), release (S, n), labels)``;
    each phase between keyframes at different times gets ``samples_per_phase``
    intervals.
    """
    if len(keyframes) < 1:
        raise ValueError("keyframes must hold at least one Keyframe")
    if samples_per_phase < 1:
        raise ValueError(f"samples_per_phase must be >= 1; got {samples_per_phase}")
    ts, modes, pres, rels, labels = [], [], [], [], []
    for j, k in enumerate(keyframes):
        if j:
            prev = keyframes[j - 1]
            if k.t < prev.t:
                raise ValueError(f"keyframes must be in time order: keyframe {j} at {k.t} s precedes {prev.t} s")
            if tuple(k.mode) != tuple(prev.mode) and k.t != prev.t:
                raise ValueError(
                    f"keyframes {j - 1} and {j} change contact modes over {k.t - prev.t:g} s; a mode change is an "
                    f"event: give two keyframes at the same time (before, after)"
                )
            if k.t > prev.t:
                for u in np.arange(1, samples_per_phase) / samples_per_phase:
                    ts.append(prev.t + u * (k.t - prev.t))
                    modes.append(prev.mode)
                    pres.append(np.asarray(prev.preload) + u * (np.asarray(k.preload) - np.asarray(prev.preload)))
                    rels.append(np.asarray(prev.release) + u * (np.asarray(k.release) - np.asarray(prev.release)))
                    labels.append("")
        ts.append(k.t)
        modes.append(k.mode)
        pres.append(np.asarray(k.preload, float))
        rels.append(np.asarray(k.release, float))
        labels.append(k.label)
    return (
        np.asarray(ts, float),
        np.asarray(modes, np.int32),
        np.asarray(pres, float),
        np.asarray(rels, float),
        tuple(labels),
    )


def trot_keyframes(
    n_feet: int = 4,
    pairs=((1, 3), (0, 2)),
    *,
    stride_period: float = 2.0,
    duty_factor: float = 0.6,
    preload: float = 0.3,
    preload_fraction: float = 0.05,
):
    """One stride of a trot, from the touchdown of ``pairs[0]`` (0-based foot indices; default
    StickyBot's front-left foot 2 and its diagonal, foot 4).

    Pair 1 (the stepping pair) and pair 2 alternate, half a stride apart, each
    in stance for ``duty_factor`` of the stride (> 1/2, so both pairs overlap
    twice). A touching-down pair is preloaded for ``preload_fraction`` of the
    stride (F_N = ``preload`` N), and a pair lifting off is released over the
    rest of the overlap (release 1 -> 0). Labels, Fig. 11: A pair 1 touches
    down; B end of pair 1's single stance (pair 2 about to touch down); C end
    of pair 2's preload; D pair 1's force reaches zero (lift-off).
    """
    T, beta, tp = float(stride_period), float(duty_factor), float(preload_fraction) * float(stride_period)
    if not T > 0:
        raise ValueError(f"stride_period must be > 0 s; got {stride_period}")
    if not 0.5 < beta < 1.0:
        raise ValueError(f"duty_factor must lie in (0.5, 1): both pairs must overlap; got {duty_factor}")
    overlap = (beta - 0.5) * T
    if not 0 < tp < overlap:
        raise ValueError(
            f"preload_fraction must lie in (0, duty_factor - 0.5) = (0, {beta - 0.5:g}) so that a preload ends "
            f"before the other pair lifts off; got {preload_fraction}"
        )
    if not preload >= 0:
        raise ValueError(f"preload must be >= 0 N (a compression); got {preload}")
    p1, p2 = (np.asarray(pr, int) for pr in pairs)
    used = np.concatenate([p1, p2])
    if len(set(used.tolist())) != len(used) or used.min() < 0 or used.max() >= n_feet:
        raise ValueError(f"pairs must name distinct feet in 0..{n_feet - 1}; got {pairs}")

    def frame(t, m1, m2, rel1=1.0, rel2=1.0, label=""):
        mode = np.full(n_feet, STANCE, int)
        pre = np.zeros(n_feet)
        rel = np.ones(n_feet)
        mode[p1], mode[p2] = m1, m2
        pre[p1] = preload if m1 == PRELOAD else 0.0
        pre[p2] = preload if m2 == PRELOAD else 0.0
        rel[p1], rel[p2] = rel1, rel2
        return Keyframe(float(t), tuple(int(v) for v in mode), tuple(pre), tuple(rel), label)

    return [
        frame(0.0, PRELOAD, STANCE, label="A"),
        frame(tp, PRELOAD, STANCE),
        frame(tp, STANCE, RELEASE, rel2=1.0),
        frame(overlap, STANCE, RELEASE, rel2=0.0),
        frame(overlap, STANCE, SWING),
        frame(T / 2, STANCE, SWING, label="B"),
        frame(T / 2, STANCE, PRELOAD),
        frame(T / 2 + tp, STANCE, PRELOAD, label="C"),
        frame(T / 2 + tp, RELEASE, STANCE, rel1=1.0),
        frame(beta * T, RELEASE, STANCE, rel1=0.0, label="D"),
        frame(beta * T, SWING, STANCE),
        frame(T, SWING, STANCE),
    ]


def com_motion(t, stride_hz: float, stride_length: float, velocity_ripple: float = 0.5, ripple_phase: float = 0.25):
    """The body's up-slope motion in a trot: position (m), velocity (m/s), acceleration (m/s^2).

    ``v(t) = v_mean (1 - ripple cos(4 pi f (t - t_slow)))`` with ``v_mean =
    stride_length f``: two steps per stride, the body slowest at ``t_slow =
    ripple_phase / (2 f)`` after each touchdown (``ripple_phase`` is a fraction
    of a step, in [0, 1)). ``ripple`` in [0, 1] (0: constant speed, no inertia).

    NOTE: the paper gives no velocity profile. The default phase 0.25 puts the
    strongest braking at each touchdown, where Fig. 11's measured path shows the
    inertial disturbances (B-C, as the opposite foot comes into contact); phase 0
    puts the slowest instant at touchdown instead, where the acceleration is zero.
    """
    t = np.asarray(t, float)
    w = 4.0 * np.pi * stride_hz
    v = stride_length * stride_hz
    r = velocity_ripple
    u = w * (t - ripple_phase / (2.0 * stride_hz))
    return v * (t - r * np.sin(u) / w), v * (1.0 - r * np.cos(u)), v * r * w * np.sin(u)


def trot_step(
    robot: Robot,
    *,
    pairs=((1, 3), (0, 2)),
    stride_hz: float = 0.5,
    stride_length: float = 0.12,
    duty_factor: float = 0.6,
    preload: float = 0.3,
    preload_fraction: float = 0.05,
    velocity_ripple: float = 0.5,
    ripple_phase: float = 0.25,
    incline_deg: float = 90.0,
    foot_angles_deg: ArrayLike | None = None,
    inertia: bool = True,
    samples_per_phase: int = 8,
    release_cap: float = 1.0,
) -> Step:
    """A trot stride as a :class:`Step` (StickyBot's by default: feet 2 and 4, then 1 and 3).

    Args:
        robot: its ``foot_positions`` are the nominal (mid-stance) positions, m.
        stride_hz: stride frequency, Hz; speed ``stride_length * stride_hz`` m/s.
        stride_length: m per stride (StickyBot: 6 cm/s at 0.5 Hz, 0.12 m).
        duty_factor: see :func:`trot_keyframes`.
        preload: N, see :func:`trot_keyframes`.
        preload_fraction: see :func:`trot_keyframes`.
        velocity_ripple: see :func:`com_motion`.
        ripple_phase: see :func:`com_motion`.
        incline_deg: degrees.
        foot_angles_deg: ``(n_feet,)`` degrees (default 0).
        inertia: include the body's acceleration (False: quasi-static, same positions).
        samples_per_phase: samples per phase between keyframes.
        release_cap: N, see :class:`Step`.

    A stance foot is fixed on the surface, so in the body frame it moves down
    by the body's travel, centred on its nominal position at mid-stance; a
    swinging foot moves back up linearly (it carries no force).
    """
    if not stride_hz > 0:
        raise ValueError(f"stride_hz must be > 0 Hz; got {stride_hz}")
    if not stride_length >= 0:
        raise ValueError(f"stride_length must be >= 0 m; got {stride_length}")
    if not release_cap > 0:
        raise ValueError(f"release_cap must be > 0 N; got {release_cap}")
    if not 0 <= velocity_ripple <= 1:
        raise ValueError(f"velocity_ripple must lie in [0, 1]; got {velocity_ripple}")
    if not 0 <= ripple_phase < 1:
        raise ValueError(f"ripple_phase must lie in [0, 1) (a fraction of a step); got {ripple_phase}")
    n = robot.n_feet
    T = 1.0 / stride_hz
    keys = trot_keyframes(
        n, pairs, stride_period=T, duty_factor=duty_factor, preload=preload, preload_fraction=preload_fraction
    )
    t, mode, pre, rel, labels = schedule(keys, samples_per_phase)
    y_c, _, a_y = com_motion(t, stride_hz, stride_length, velocity_ripple, ripple_phase)
    nominal = np.asarray(robot.foot_positions, float)
    pos = np.repeat(nominal[None], len(t), 0)
    beta = duty_factor
    for j in range(n):
        # Foot j's touchdown phase: pair 1 at 0, pair 2 at T/2 (other feet stay planted).
        td = 0.0 if j in pairs[0] else (T / 2 if j in pairs[1] else None)
        if td is None:
            pos[:, j, 1] = nominal[j, 1]
            continue
        tau = np.mod(t - td, T)
        # A swinging foot belongs to the stance before it (at t = T, tau wraps to 0).
        tau = np.where((mode[:, j] == SWING) & (tau <= beta * T), tau + T, tau)
        t_mid = t - tau + beta * T / 2
        stance_y = nominal[j, 1] + com_motion(t_mid, stride_hz, stride_length, velocity_ripple, ripple_phase)[0] - y_c
        lift_y = nominal[j, 1] + (
            com_motion(t_mid, stride_hz, stride_length, velocity_ripple, ripple_phase)[0]
            - com_motion(t_mid + beta * T / 2, stride_hz, stride_length, velocity_ripple, ripple_phase)[0]
        )
        land_y = nominal[j, 1] + (
            com_motion(t_mid + T, stride_hz, stride_length, velocity_ripple, ripple_phase)[0]
            - com_motion(t_mid + T - beta * T / 2, stride_hz, stride_length, velocity_ripple, ripple_phase)[0]
        )
        u = np.clip((tau - beta * T) / ((1 - beta) * T), 0.0, 1.0)
        in_stance = mode[:, j] != SWING
        pos[:, j, 1] = np.where(in_stance, stance_y, lift_y + u * (land_y - lift_y))
    ang = np.zeros(n) if foot_angles_deg is None else np.asarray(foot_angles_deg, float)
    if ang.shape != (n,):
        raise ValueError(f"foot_angles_deg must have shape (n_feet,) = ({n},) in degrees; got {ang.shape}")
    acc = np.zeros((len(t), 3))
    if inertia:
        acc[:, 1] = a_y
    return Step(
        t=t,
        mode=mode,
        preload=pre,
        release=rel,
        foot_positions=pos,
        foot_angles_deg=np.repeat(ang[None], len(t), 0),
        incline_deg=np.full(len(t), float(incline_deg)),
        com_accel=acc,
        release_cap=np.asarray(float(release_cap)),
        labels=labels,
    )
