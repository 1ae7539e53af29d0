"""The experiment sections of the structured config (``experiment.<section>``, one dataclass per
kind's options), their shared pieces (grids, axes, contact models), and :class:`ConfigError`, which
every range check raises. :mod:`.schema` assembles them into the config.

Defaults live in the library; the sections read them rather than copying them.
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass, field

import numpy as np

from gecko_jax.analyses.design import DesignSpace
from gecko_jax.analyses.gait import GaitSettings, trot_step
from gecko_jax.model.contact import Coulomb, Microspine, PreloadAdhesion
from gecko_jax.model.limit_surface import PatchModel


def _defaults(cls) -> dict:
    return {f.name: f.default for f in dataclasses.fields(cls)}


_SPACE = _defaults(DesignSpace)
_PATCH = PatchModel()
_PRELOAD = _defaults(PreloadAdhesion)
_COULOMB = _defaults(Coulomb)
_SPINE = _defaults(Microspine)
_STEP = {k: p.default for k, p in inspect.signature(trot_step).parameters.items()}  # trot_step's keywords
_GAIT_SOLVER = GaitSettings()


class ConfigError(ValueError):
    """A config value out of its accepted range; the message names the key."""


@dataclass
class GridConfig:
    start: float = 0.0
    stop: float = 90.0
    step: float = 1.0

    def check(self, key: str, unit: str = "deg"):
        if not self.step > 0:
            raise ConfigError(f"{key}.step must be > 0 {unit}; got {self.step}")
        if not self.stop >= self.start:
            raise ConfigError(f"{key} is an empty grid: stop {self.stop} < start {self.start}")

    def astuple(self):
        return (self.start, self.stop, self.step)


@dataclass
class DesignConfig:
    """Design-study settings (gecko_jax.analyses.design); used by experiments of kind 'design'."""

    inclines_deg: list[float] = field(default_factory=lambda: [90.0, 110.0, 135.0, 180.0])
    lateral_internal: bool = _SPACE["lateral_internal"]
    mirror_symmetric: bool = _SPACE["mirror"]
    optimize_tail: bool = True
    tail_range: list[float] = field(default_factory=lambda: list(_SPACE["tail_range"]))
    alpha_range: list[float] = field(default_factory=lambda: list(_SPACE["alpha_range"]))
    envelope: list[float] = field(default_factory=lambda: list(_SPACE["envelope"]))  # |x| <= ex, |y| <= ey, m
    min_spacing: float = _SPACE["min_spacing"]
    temperature: float = _SPACE["temperature"]
    steps: int = 100
    learning_rate: float = 0.02
    starts: int = 3
    angle_starts: int = 6
    log_every: int = 5

    def check(self, key: str):
        # Ranges of the design space are checked by gecko_jax.analyses.design.DesignSpace (Config.__post_init__).
        for k in ("steps", "starts", "angle_starts", "log_every"):
            if getattr(self, k) < 1:
                raise ConfigError(f"{key}.{k} must be >= 1; got {getattr(self, k)}")
        if not self.learning_rate > 0:
            raise ConfigError(f"{key}.learning_rate must be > 0; got {self.learning_rate}")


@dataclass
class LimitSurfaceConfig:
    """Limit-surface experiment (gecko_jax.model.limit_surface); used by experiments of kind 'limit_surface'."""

    csv: str | None = None  # measured F_L,F_T,F_N (N) [,trial,path]; null: the synthetic patch
    patch_mu: float = _PATCH.mu
    patch_alpha_deg: float = _PATCH.alpha_deg
    patch_f_max: float = _PATCH.f_max
    paths: int = 300
    repeats: int = 3
    noise: float = 0.04
    bootstrap: int = 100
    toe_angles_deg: list[float] = field(default_factory=lambda: [-45.0, -15.0, 15.0, 45.0])
    cap: float = 100.0
    slice_halfwidth: float = 0.6
    ln_tangential: float = 2.0

    def check(self, key: str):
        if not (self.patch_mu > 0 and 0 < self.patch_alpha_deg < 90 and self.patch_f_max > 0):
            raise ConfigError(f"{key}: need patch_mu > 0, patch_alpha_deg in (0, 90), patch_f_max > 0")
        if self.paths < 4 or self.repeats < 1:
            raise ConfigError(f"{key}.paths must be >= 4 and {key}.repeats >= 1")
        if self.noise < 0:
            raise ConfigError(f"{key}.noise must be >= 0 N; got {self.noise}")
        if len(self.toe_angles_deg) < 1:
            raise ConfigError(f"{key}.toe_angles_deg must list at least one toe")
        if not self.cap > 0:
            raise ConfigError(f"{key}.cap must be > 0 N; got {self.cap}")


# GaitConfig's fields that shape the stride, in trot_step's order.
STRIDE_FIELDS = ("stride_length", "duty_factor", "preload", "preload_fraction", "velocity_ripple", "ripple_phase")


@dataclass
class GaitConfig:
    """A climbing step (gecko_jax.analyses.gait); used by experiments of kind 'climbing_step'."""

    # The step's defaults are gecko_jax.analyses.gait.trot_step's. pairs: 0-based; pairs[0][0] is plotted.
    pairs: list[list[int]] = field(default_factory=lambda: [list(p) for p in _STEP["pairs"]])
    stride_hz: float = _STEP["stride_hz"]
    stride_length: float = _STEP["stride_length"]  # m (6 cm/s at 0.5 Hz)
    duty_factor: float = _STEP["duty_factor"]
    preload: float = _STEP["preload"]  # N, compression at touchdown
    preload_fraction: float = _STEP["preload_fraction"]  # of the stride
    velocity_ripple: float = _STEP["velocity_ripple"]  # COM speed ripple, fraction of the mean
    ripple_phase: float = _STEP["ripple_phase"]  # slowest instant, a fraction of a step after each touchdown
    foot_angles_deg: list[float] | None = None  # null: every foot at 0 (aligned)
    samples_per_phase: int = _STEP["samples_per_phase"]
    release_cap: float = _STEP["release_cap"]  # N
    floor: float = 0.1  # N, least-effort margin floor
    floor_cap_fraction: float = 0.9  # a sample whose max margin is lower gets this fraction of it
    speed_hz: GridConfig = field(default_factory=lambda: GridConfig(0.25, 2.0, 0.05))
    tradeoff_points: int = 21
    # Random samples per case that trust-constr checks too (HiGHS' QP checks every sample; trust-constr's
    # barrier can stall for seconds at a sample, so the main job leaves it to the tests: 0).
    reference_checks: int = 0
    t_final: float = _GAIT_SOLVER.t_final  # gecko_jax.analyses.gait.GaitSettings

    def stride(self) -> dict:
        """The stride's shape, the fields of :data:`STRIDE_FIELDS`, as ``trot_step`` takes it (and the step's
        files record it)."""
        return {k: getattr(self, k) for k in STRIDE_FIELDS}

    def check(self, key: str):
        if not self.floor >= 0:
            raise ConfigError(f"{key}.floor must be >= 0 N; got {self.floor}")
        if not 0 < self.floor_cap_fraction < 1:
            raise ConfigError(f"{key}.floor_cap_fraction must lie in (0, 1); got {self.floor_cap_fraction}")
        if not self.speed_hz.start > 0:
            raise ConfigError(f"{key}.speed_hz.start must be > 0 Hz; got {self.speed_hz.start}")
        if not self.speed_hz.step > 0:
            raise ConfigError(f"{key}.speed_hz.step must be > 0 Hz; got {self.speed_hz.step}")
        if not self.speed_hz.stop >= self.speed_hz.start:
            raise ConfigError(
                f"{key}.speed_hz is an empty grid: stop {self.speed_hz.stop} < start {self.speed_hz.start}"
            )
        for k, least in (("tradeoff_points", 2), ("samples_per_phase", 1)):
            if getattr(self, k) < least:
                raise ConfigError(f"{key}.{k} must be >= {least}; got {getattr(self, k)}")
        if self.reference_checks < 0:
            raise ConfigError(f"{key}.reference_checks must be >= 0; got {self.reference_checks}")
        if not self.t_final > 0:
            raise ConfigError(f"{key}.t_final must be > 0; got {self.t_final}")


@dataclass
class AxisConfig:
    """One grid axis: ``start``/``stop``/``step`` (stop included), or an explicit ``values`` list."""

    start: float | None = None
    stop: float | None = None
    step: float | None = None
    values: list[float] | None = None

    def array(self, key: str) -> np.ndarray:
        from gecko_jax.workflows.sweeps import grid_axis

        ranged = [v is not None for v in (self.start, self.stop, self.step)]
        if self.values is not None:
            if any(ranged):
                raise ConfigError(f"{key}: give either values or start/stop/step, not both")
            if len(self.values) == 0:
                raise ConfigError(f"{key}.values must hold at least one value")
            return np.asarray(self.values, float)
        if not all(ranged):
            raise ConfigError(f"{key} needs start, stop and step (or values)")
        try:
            return grid_axis(self.start, self.stop, self.step)
        except ValueError as e:
            raise ConfigError(f"{key}: {e}") from None


@dataclass
class SupportRegionConfig:
    """Robust support region (kind 'support_region'): margin over COM offsets at a few inclines."""

    inclines_deg: list[float] = field(default_factory=lambda: [0.0, 90.0, 135.0, 180.0])
    # COM offsets (m). Unset (the default): the contacts' x-y extent (feet and tail)
    # widened by margin_m on every side, on a step_m grid that holds 0.
    com_dx: AxisConfig = field(default_factory=AxisConfig)
    com_dy: AxisConfig = field(default_factory=AxisConfig)
    margin_m: float = 0.15
    step_m: float = 0.0125
    floor: float = 0.1  # N
    angles: str = "best"  # best: each incline's best DOF values at the nominal COM; given: the DOF defaults
    best_step_deg: float = 15.0  # grid step of the best-angle search, deg

    def check(self, key: str):
        if len(self.inclines_deg) == 0:
            raise ConfigError(f"{key}.inclines_deg must list at least one incline")
        if self.angles not in ("best", "given"):
            raise ConfigError(f"{key}.angles must be 'best' or 'given'; got {self.angles!r}")
        if not self.floor >= 0:
            raise ConfigError(f"{key}.floor must be >= 0 N; got {self.floor}")
        if not 0 < self.best_step_deg <= 90:
            raise ConfigError(f"{key}.best_step_deg must lie in (0, 90] deg; got {self.best_step_deg}")
        if not (self.margin_m >= 0 and self.step_m > 0):
            raise ConfigError(f"{key}: need margin_m >= 0 m and step_m > 0 m; got {self.margin_m}, {self.step_m}")

    def com_axes(self, robot, key: str):
        """``(com_dx, com_dy)`` arrays, m: as configured, or the contacts' extent plus ``margin_m``."""
        out = []
        for i, name in enumerate(("com_dx", "com_dy")):
            a = getattr(self, name)
            if a.values is None and a.start is None and a.stop is None and a.step is None:
                xy = np.asarray(robot.foot_positions, float)[:, i]
                if robot.tail_position is not None:
                    xy = np.append(xy, float(np.asarray(robot.tail_position)[i]))
                lo = np.floor((xy.min() - self.margin_m) / self.step_m)
                hi = np.ceil((xy.max() + self.margin_m) / self.step_m)
                out.append(np.arange(lo, hi + 1) * self.step_m)
            else:
                out.append(a.array(f"{key}.{name}"))
        return tuple(out)


@dataclass
class PassiveAnkleConfig:
    """Passive (caster) ankles on the feet of ``experiment.rear_dof`` (kind 'passive_ankle')."""

    starts: int = 6  # initial ankle angles per incline: aligned, reversed, then random
    max_iter: int = 100
    tol_deg: float = 1e-6  # fixed point: no ankle turns by more than this in one iteration
    relaxation: float = 1.0  # new angle = old + relaxation * (aligned - old); 1: plain iteration

    def check(self, key: str):
        if self.starts < 1 or self.max_iter < 1:
            raise ConfigError(f"{key}.starts and {key}.max_iter must be >= 1")
        if not self.tol_deg > 0:
            raise ConfigError(f"{key}.tol_deg must be > 0 deg; got {self.tol_deg}")
        if not 0 < self.relaxation <= 1:
            raise ConfigError(f"{key}.relaxation must lie in (0, 1]; got {self.relaxation}")


def _axis(key: str, v) -> AxisConfig:
    if isinstance(v, AxisConfig):
        return v
    if isinstance(v, (list, tuple)):
        v = {"values": list(v)}
    elif isinstance(v, (int, float)) and not isinstance(v, bool):
        v = {"values": [v]}
    if not isinstance(v, dict):
        raise ConfigError(f"{key} must be {{start, stop, step}}, {{values: [...]}} or a list of numbers; got {v!r}")
    unknown = sorted(set(v) - {"start", "stop", "step", "values"})
    if unknown:
        raise ConfigError(f"{key} has unknown keys {unknown}; accepted: start, stop, step, values")
    try:

        def num(x):
            return None if x is None else float(x)

        values = v.get("values")
        return AxisConfig(
            num(v.get("start")),
            num(v.get("stop")),
            num(v.get("step")),
            None if values is None else [float(x) for x in values],
        )
    except (TypeError, ValueError):
        raise ConfigError(f"{key} must hold numbers; got {v!r}") from None


CONTACT_MODELS = ("directional_adhesion", "coulomb", "microspine", "unilateral")


@dataclass
class ContactModelConfig:
    """A contact model (gecko_jax.model.contact); fields a model does not use are ignored."""

    model: str = "directional_adhesion"  # one of CONTACT_MODELS
    mu: float = 1.0  # directional_adhesion, coulomb
    alpha_deg: float = 25.0  # directional_adhesion
    f_max: float = 3.0  # N: directional_adhesion (tangential), microspine (along T)
    fn_max: float | None = 3.0  # N, the leg's largest push (null: none)
    facets: int = _COULOMB["facets"]  # coulomb pyramid faces
    beta_deg: float = _SPINE["beta_deg"]  # microspine pull-off angle
    gamma_deg: float = _SPINE["gamma_deg"]  # microspine lateral half-angle

    def limit(self, key: str):
        import gecko_jax as gj
        from gecko_jax.model.validation import check_limit

        try:
            if self.model == "directional_adhesion":
                lim = gj.DirectionalAdhesion(
                    float(self.mu),
                    float(self.alpha_deg),
                    float(self.f_max),
                    None if self.fn_max is None else float(self.fn_max),
                )
                check_limit(lim)
                return lim
            if self.model == "coulomb":
                return gj.Coulomb(float(self.mu), int(self.facets), None if self.fn_max is None else float(self.fn_max))
            if self.model == "microspine":
                return gj.Microspine(
                    float(self.beta_deg),
                    float(self.gamma_deg),
                    float(self.f_max),
                    None if self.fn_max is None else float(self.fn_max),
                )
            if self.model == "unilateral":
                return gj.Unilateral(None if self.fn_max is None else float(self.fn_max))
        except ValueError as e:
            raise ConfigError(
                f"{key}.{str(e).split('.', 1)[-1] if str(e).split('.', 1)[0].isidentifier() else e}"
            ) from None
        raise ConfigError(f"{key}.model must be one of {CONTACT_MODELS}; got {self.model!r}")


def _microspine():
    return ContactModelConfig(model="microspine")


@dataclass
class TerrainConfig:
    """Terrain experiments (kinds corner, pole, wall_to_ceiling, rough): surfaces and contact models."""

    feet: ContactModelConfig = field(default_factory=ContactModelConfig)
    compare: ContactModelConfig | None = field(default_factory=_microspine)  # a second feet model, or null
    tail: ContactModelConfig = field(default_factory=lambda: ContactModelConfig(model="unilateral", fn_max=None))
    contacts: dict[str, ContactModelConfig] = field(default_factory=dict)  # per foot ("foot1", ...): overrides feet
    corner_deg: GridConfig = field(default_factory=lambda: GridConfig(60.0, 180.0, 5.0))
    radius_m: GridConfig = field(default_factory=lambda: GridConfig(0.02, 0.30, 0.01))
    pole_spread_deg: float = 120.0  # the radius sweep's spread
    spread_deg: GridConfig = field(default_factory=lambda: GridConfig(30.0, 330.0, 10.0))
    pole_radius_m: float = 0.05  # the spread sweep's radius
    pitch_deg: GridConfig = field(default_factory=lambda: GridConfig(0.0, 90.0, 2.5))
    cone_deg: list[float] = field(default_factory=lambda: [0.0, 10.0, 20.0, 30.0, 40.0])
    samples: int = 1000  # rough: scenes per cone angle and model
    cases_written: int = 20  # rough: scenes per model written to terrain.json
    highs_checks: int = 24  # points re-solved by HiGHS per curve (rough: per cone angle and model)

    def check(self, key: str):
        self.feet.limit(f"{key}.feet")
        if self.compare is not None:
            self.compare.limit(f"{key}.compare")
        self.tail.limit(f"{key}.tail")
        for name, c in self.contacts.items():
            c.limit(f"{key}.contacts.{name}")
        for k in ("corner_deg", "radius_m", "spread_deg", "pitch_deg"):
            getattr(self, k).check(f"{key}.{k}")
        if not (0 < self.corner_deg.start and self.corner_deg.stop <= 180):
            raise ConfigError(
                f"{key}.corner_deg must lie in (0, 180] deg; got {self.corner_deg.start} .. {self.corner_deg.stop}"
            )
        if not self.radius_m.start > 0 or not self.pole_radius_m > 0:
            raise ConfigError(f"{key}.radius_m and pole_radius_m must be > 0 m")
        if not (0 < self.spread_deg.start and self.spread_deg.stop < 360) or not 0 < self.pole_spread_deg < 360:
            raise ConfigError(f"{key}.spread_deg and pole_spread_deg must lie in (0, 360) deg")
        if not (0 <= self.pitch_deg.start and self.pitch_deg.stop <= 90):
            raise ConfigError(f"{key}.pitch_deg must lie in [0, 90] deg")
        bad = [c for c in self.cone_deg if not 0 <= c < 90]
        if bad or not self.cone_deg:
            raise ConfigError(f"{key}.cone_deg must be a non-empty list in [0, 90) deg; got {self.cone_deg}")
        for k, least in (("samples", 1), ("cases_written", 0), ("highs_checks", 0)):
            if getattr(self, k) < least:
                raise ConfigError(f"{key}.{k} must be >= {least}; got {getattr(self, k)}")

    def feet_limits(self, n_feet: int, base: ContactModelConfig, key: str):
        names = [f"foot{i + 1}" for i in range(n_feet)]
        unknown = sorted(set(self.contacts) - set(names))
        if unknown:
            raise ConfigError(f"{key}.contacts.{unknown[0]} is not a foot of this robot; its feet: {', '.join(names)}")
        return [
            self.contacts[nm].limit(f"{key}.contacts.{nm}") if nm in self.contacts else base.limit(f"{key}.feet")
            for nm in names
        ]


@dataclass
class TailStudyConfig:
    """The tail's two formulations and the front limbs' adhesion demand (kind 'tail_study')."""

    inclines_deg: GridConfig = field(default_factory=lambda: GridConfig(0.0, 180.0, 1.0))
    front_feet: list[int] | None = None  # 0-based; null: the feet ahead of the COM (y > 0)

    def check(self, key: str):
        self.inclines_deg.check(f"{key}.inclines_deg")
        if not (0 <= self.inclines_deg.start and self.inclines_deg.stop <= 180):
            raise ConfigError(
                f"{key}.inclines_deg must lie in [0, 180] deg; got {self.inclines_deg.start} .. "
                f"{self.inclines_deg.stop}"
            )


@dataclass
class PreloadConfig:
    """Preload-dependent adhesion (gecko_jax.model.contact.PreloadAdhesion) through the step (kind 'preload')."""

    # gecko_jax.model.contact.PreloadAdhesion's defaults.
    alpha_full_deg: float = _PRELOAD["alpha_full_deg"]  # saturated alpha* (Sec. II: 700 um, full preload)
    alpha_light_deg: float = _PRELOAD["alpha_light_deg"]  # alpha* at preload_light (Sec. VI: light preload)
    preload_light: float = _PRELOAD["preload_light"]  # N; the fig11 step's preload
    preloads: GridConfig = field(default_factory=lambda: GridConfig(0.05, 2.0, 0.05))  # N
    dynamic: bool = True  # also at the configured speed, with the body's inertia
    bisection_steps: int = 24  # on the sign of d min_margin / d preload
    reference_checks: int = 6  # preloads whose binding sample HiGHS re-solves

    def check(self, key: str):
        try:
            self.model(1.0, 3.0)
        except ValueError as e:
            raise ConfigError(f"{key}.{str(e).split('PreloadAdhesion.', 1)[-1]}") from None
        if not self.preloads.start > 0:
            raise ConfigError(f"{key}.preloads.start must be > 0 N; got {self.preloads.start}")
        if not self.preloads.step > 0 or not self.preloads.stop >= self.preloads.start:
            raise ConfigError(f"{key}.preloads must be a non-empty grid with step > 0 N")
        for k in ("bisection_steps", "reference_checks"):
            if getattr(self, k) < 0:
                raise ConfigError(f"{key}.{k} must be >= 0; got {getattr(self, k)}")

    def model(self, mu, f_max):
        from gecko_jax.model.contact import PreloadAdhesion

        return PreloadAdhesion(
            float(mu), float(f_max), float(self.alpha_full_deg), float(self.alpha_light_deg), float(self.preload_light)
        )


@dataclass
class RegionConfig:
    """Exact robust support regions (gecko_jax.analyses.regions; kind 'region')."""

    inclines_deg: list[float] = field(default_factory=lambda: [0.0, 90.0, 135.0, 180.0])
    floor: float = 0.1  # N
    tol: float = 0.01  # area gap, a fraction of the outer polygon's area
    margin_m: float = 0.15  # box: the contacts' extent widened by this on every side, m
    angles: str = "best"  # best: each incline's best DOF values at the nominal COM; given: the DOF defaults
    best_step_deg: float = 15.0
    grid_step_m: float = 0.0125  # the grid-based support region drawn beneath (and checked against)
    other_robots: list[str] = field(default_factory=lambda: ["hexapod"])  # configs/robot names, at other_incline_deg
    other_incline_deg: float = 135.0
    corner_deg: float | None = 120.0  # a non-coplanar case: the robot in a vertical inside corner (null: none)
    highs_directions: int = 24  # HiGHS support-function checks per case

    def check(self, key: str):
        if not self.inclines_deg:
            raise ConfigError(f"{key}.inclines_deg must list at least one incline")
        bad = [x for x in self.inclines_deg + [self.other_incline_deg] if not -180 <= x <= 180]
        if bad:
            raise ConfigError(f"{key}.inclines_deg must lie in [-180, 180] deg; got {bad[0]}")
        if not self.floor >= 0:
            raise ConfigError(f"{key}.floor must be >= 0 N; got {self.floor}")
        if not 0 < self.tol < 1:
            raise ConfigError(f"{key}.tol must lie in (0, 1); got {self.tol}")
        if not (self.margin_m > 0 and self.grid_step_m > 0):
            raise ConfigError(
                f"{key}: need margin_m > 0 m and grid_step_m > 0 m; got {self.margin_m}, {self.grid_step_m}"
            )
        if self.angles not in ("best", "given"):
            raise ConfigError(f"{key}.angles must be 'best' or 'given'; got {self.angles!r}")
        if not 0 < self.best_step_deg <= 90:
            raise ConfigError(f"{key}.best_step_deg must lie in (0, 90] deg; got {self.best_step_deg}")
        if self.corner_deg is not None and not 0 < self.corner_deg <= 180:
            raise ConfigError(f"{key}.corner_deg must lie in (0, 180] deg or be null; got {self.corner_deg}")
        if self.highs_directions < 0:
            raise ConfigError(f"{key}.highs_directions must be >= 0; got {self.highs_directions}")


@dataclass
class CapacityConfig:
    """Load capacities (gecko_jax.analyses.capacity; kind 'capacity')."""

    floor: float = 0.1  # N
    tool_point: list[float] = field(default_factory=lambda: [0.0, 0.10, 0.0])  # body frame, m (10 cm ahead)
    tool_incline_deg: float = 90.0  # the tool pushes into a vertical wall (-z, into the surface)
    tool_dof: str = "rear"  # the angle DOF swept for the tool force
    tool_angles: GridConfig = field(default_factory=lambda: GridConfig(0.0, 180.0, 15.0))  # deg
    payload_point: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # body frame, m (at the COM)
    inclines: GridConfig = field(default_factory=lambda: GridConfig(0.0, 180.0, 15.0))  # deg: payload, acceleration
    highs_checks: int = 6  # HiGHS re-solves per curve

    def check(self, key: str):
        if not self.floor >= 0:
            raise ConfigError(f"{key}.floor must be >= 0 N; got {self.floor}")
        for name in ("tool_point", "payload_point"):
            v = getattr(self, name)
            if len(v) != 3:
                raise ConfigError(f"{key}.{name} must be 3 numbers (body frame, m); got {v}")
        if not -180 <= self.tool_incline_deg <= 180:
            raise ConfigError(f"{key}.tool_incline_deg must lie in [-180, 180] deg; got {self.tool_incline_deg}")
        for name in ("tool_angles", "inclines"):
            getattr(self, name).check(f"{key}.{name}")
        if not (-180 <= self.inclines.start and self.inclines.stop <= 180):
            raise ConfigError(f"{key}.inclines must lie in [-180, 180] deg")
        if self.highs_checks < 0:
            raise ConfigError(f"{key}.highs_checks must be >= 0; got {self.highs_checks}")


@dataclass
class DesignRegionConfig:
    """Foot positions that maximize the robust region's area (kind 'design_region')."""

    incline_deg: float = 135.0
    floor: float = 0.1  # N
    directions: int = 32  # fixed support directions of the differentiable area
    steps: int = 60
    learning_rate: float = 0.004  # m per Adam step
    best_step_deg: float = 15.0  # the foot angles: StickyBot's best at this incline, nominal COM

    def check(self, key: str):
        if not -180 <= self.incline_deg <= 180:
            raise ConfigError(f"{key}.incline_deg must lie in [-180, 180] deg; got {self.incline_deg}")
        if not self.floor >= 0:
            raise ConfigError(f"{key}.floor must be >= 0 N; got {self.floor}")
        if self.directions < 8 or self.steps < 1 or not self.learning_rate > 0:
            raise ConfigError(f"{key}: need directions >= 8, steps >= 1 and learning_rate > 0")
        if not 0 < self.best_step_deg <= 90:
            raise ConfigError(f"{key}.best_step_deg must lie in (0, 90] deg; got {self.best_step_deg}")


@dataclass
class ActuationConfig:
    """Torque-limited legs (gecko_jax.model.legs; kinds 'actuation', 'posture', 'motor_sizing').

    Every kind needs a robot with legs (robot.urdf), e.g. ``robot=stickybot_legs``.
    """

    # N: the pads' own tangential cap once torque rows stand in for the actuators (the paper's
    # adhesive patches hold 15-20 N ultimately; its 3 N was the actuator stand-in). The adhesion
    # group's f_max (3 N) draws the paper's model beside.
    pad_f_max: float = 15.0
    inclines: GridConfig = field(default_factory=lambda: GridConfig(0.0, 180.0, 2.0))  # actuation, deg
    case_every_deg: float = 15.0  # actuation: a case in actuation.json every this many degrees
    heights: GridConfig = field(default_factory=lambda: GridConfig(0.008, 0.032, 0.001))  # posture: body height, m
    posture_inclines_deg: list[float] = field(default_factory=lambda: [90.0, 135.0])
    sizing_inclines_deg: list[float] = field(default_factory=lambda: [0.0, 45.0, 90.0, 135.0, 180.0])
    sizing_rear_deg: float = 180.0  # motor_sizing: the rear DOF's angle at every incline (reversed)
    sizing_floor: float = 0.5  # N: the worst-case margin the motors must keep
    # kg per N m of effort limit: a 9 g micro servo per 0.176 N m (SG90 class), the budget's weight.
    motor_mass_per_Nm: float = 0.051
    steps: int = 600
    learning_rate: float = 0.02  # Adam, on log tau_max
    penalty: float = 50.0  # per N^2 of margin below the floor, in units of the budget (kg)
    highs_checks: int = 6

    def check(self, key: str):
        if not self.pad_f_max > 0:
            raise ConfigError(f"{key}.pad_f_max must be > 0 N; got {self.pad_f_max}")
        self.inclines.check(f"{key}.inclines")
        self.heights.check(f"{key}.heights", unit="m")
        if not (-180 <= self.inclines.start and self.inclines.stop <= 180):
            raise ConfigError(f"{key}.inclines must lie in [-180, 180] deg")
        if not self.heights.start > 0:
            raise ConfigError(f"{key}.heights must be > 0 m (the body above the surface); got {self.heights.start}")
        for name in ("posture_inclines_deg", "sizing_inclines_deg"):
            v = getattr(self, name)
            if not v or any(not -180 <= x <= 180 for x in v):
                raise ConfigError(f"{key}.{name} must list inclines in [-180, 180] deg; got {v}")
        if not self.case_every_deg > 0:
            raise ConfigError(f"{key}.case_every_deg must be > 0 deg; got {self.case_every_deg}")
        if not self.sizing_floor >= 0:
            raise ConfigError(f"{key}.sizing_floor must be >= 0 N; got {self.sizing_floor}")
        if not self.motor_mass_per_Nm > 0:
            raise ConfigError(f"{key}.motor_mass_per_Nm must be > 0 kg/(N m); got {self.motor_mass_per_Nm}")
        if self.steps < 1 or not self.learning_rate > 0 or not self.penalty > 0:
            raise ConfigError(f"{key}: need steps >= 1, learning_rate > 0 and penalty > 0")
        if self.highs_checks < 0:
            raise ConfigError(f"{key}.highs_checks must be >= 0; got {self.highs_checks}")
