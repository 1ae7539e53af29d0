"""Structured configs: the schema every composed config is merged into and validated against.

A wrong type fails in OmegaConf's merge (its message names the full key); an
out-of-range value fails in ``__post_init__`` with a message naming the key.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
from omegaconf import DictConfig, OmegaConf

from gecko_jax.design import DesignSpace
from gecko_jax.limit_surface import PatchModel

# Defaults live in the library; the schema reads them rather than copying them.
_SPACE = {f.name: f.default for f in dataclasses.fields(DesignSpace)}
_PATCH = PatchModel()


class ConfigError(ValueError):
    pass


@dataclass
class RobotConfig:
    foot_positions: List[List[float]] = field(default_factory=lambda: [
        [0.08, 0.14, -0.02], [-0.08, 0.14, -0.02], [-0.08, -0.14, -0.02], [0.08, -0.14, -0.02]])
    mass: float = 0.45
    tail_position: Optional[List[float]] = field(default_factory=lambda: [0.0, -0.47, -0.02])

    def __post_init__(self):
        import gecko_jax as gj
        from gecko_jax.validation import check_robot

        fp = np.asarray(self.foot_positions, dtype=float)
        tp = None if self.tail_position is None else np.asarray(self.tail_position, dtype=float)
        # The library's messages start with the field name; the key prefix makes them config keys.
        try:
            check_robot(gj.Robot(fp, float(self.mass), tp))
        except ValueError as e:
            raise ConfigError(f"robot.{e}") from None

    def robot(self):
        import gecko_jax as gj

        return gj.Robot(np.asarray(self.foot_positions, float), float(self.mass),
                        None if self.tail_position is None else np.asarray(self.tail_position, float))


@dataclass
class AdhesionConfig:
    mu: float = 1.0
    alpha_deg: float = 25.0
    f_max: float = 3.0

    def __post_init__(self):
        import gecko_jax as gj
        from gecko_jax.validation import check_limit

        try:
            check_limit(gj.DirectionalAdhesion(float(self.mu), float(self.alpha_deg), float(self.f_max)))
        except ValueError as e:
            raise ConfigError(f"adhesion.{e}") from None

    def limit(self):
        import gecko_jax as gj

        return gj.DirectionalAdhesion(float(self.mu), float(self.alpha_deg), float(self.f_max))


@dataclass
class SolverConfig:
    """gecko_jax.BarrierSettings plus where and how to run (dtype, devices, progress)."""

    dtype: str = "float64"
    t_final: Optional[float] = None  # None: the dtype's default (2e4 float64, 5e3 float32); .inf: exact LP
    max_iter: int = 40
    chunk_size: int = 2048
    devices: Optional[int] = None  # None: all jax.devices() (one host device per core)
    progress: bool = True

    def __post_init__(self):
        if self.dtype not in ("float64", "float32"):
            raise ConfigError(f"solver.dtype must be 'float64' or 'float32'; got {self.dtype!r}")
        if self.devices is not None and self.devices < 1:
            raise ConfigError(f"solver.devices must be >= 1 or null (all); got {self.devices}")
        try:
            self.settings()
        except ValueError as e:
            raise ConfigError("solver." + str(e).replace("BarrierSettings.", "")) from None

    def settings(self):
        import gecko_jax as gj
        from gecko_jax.solver import check_settings

        base = gj.BarrierSettings.for_dtype(self.dtype)
        settings = gj.BarrierSettings(
            t_final=base.t_final if self.t_final is None else float(self.t_final),
            max_iter=int(self.max_iter), chunk_size=int(self.chunk_size),
        )
        check_settings(settings, self.dtype)
        return settings


@dataclass
class GridConfig:
    start: float = 0.0
    stop: float = 90.0
    step: float = 1.0

    def check(self, key: str):
        if not self.step > 0:
            raise ConfigError(f"{key}.step must be > 0 deg; got {self.step}")
        if not self.stop >= self.start:
            raise ConfigError(f"{key} is an empty grid: stop {self.stop} < start {self.start}")

    def astuple(self):
        return (self.start, self.stop, self.step)


@dataclass
class DesignConfig:
    """Design-study settings (gecko_jax.design); used by experiments of kind 'design'."""

    inclines_deg: List[float] = field(default_factory=lambda: [90.0, 110.0, 135.0, 180.0])
    lateral_internal: bool = _SPACE["lateral_internal"]
    mirror_symmetric: bool = _SPACE["mirror"]
    optimize_tail: bool = True
    tail_range: List[float] = field(default_factory=lambda: list(_SPACE["tail_range"]))
    alpha_range: List[float] = field(default_factory=lambda: list(_SPACE["alpha_range"]))
    envelope: List[float] = field(default_factory=lambda: list(_SPACE["envelope"]))  # |x| <= ex, |y| <= ey, m
    min_spacing: float = _SPACE["min_spacing"]
    temperature: float = _SPACE["temperature"]
    steps: int = 100
    learning_rate: float = 0.02
    starts: int = 3
    angle_starts: int = 6
    log_every: int = 5

    def check(self, key: str):
        # Ranges of the design space are checked by gecko_jax.design.DesignSpace (Config.__post_init__).
        for k in ("steps", "starts", "angle_starts", "log_every"):
            if getattr(self, k) < 1:
                raise ConfigError(f"{key}.{k} must be >= 1; got {getattr(self, k)}")
        if not self.learning_rate > 0:
            raise ConfigError(f"{key}.learning_rate must be > 0; got {self.learning_rate}")


@dataclass
class LimitSurfaceConfig:
    """Limit-surface experiment (gecko_jax.limit_surface); used by experiments of kind 'limit_surface'."""

    csv: Optional[str] = None  # measured F_L,F_T,F_N (N) [,trial,path]; null: the synthetic patch
    patch_mu: float = _PATCH.mu
    patch_alpha_deg: float = _PATCH.alpha_deg
    patch_f_max: float = _PATCH.f_max
    paths: int = 300
    repeats: int = 3
    noise: float = 0.04
    bootstrap: int = 100
    toe_angles_deg: List[float] = field(default_factory=lambda: [-45.0, -15.0, 15.0, 45.0])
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


@dataclass
class GaitConfig:
    """A climbing step (gecko_jax.gait); used by experiments of kind 'climbing_step'."""

    pairs: List[List[int]] = field(default_factory=lambda: [[1, 3], [0, 2]])  # 0-based; pairs[0][0] is plotted
    stride_hz: float = 0.5
    stride_length: float = 0.12  # m (6 cm/s at 0.5 Hz)
    duty_factor: float = 0.6
    preload: float = 0.3  # N, compression at touchdown
    preload_fraction: float = 0.05  # of the stride
    velocity_ripple: float = 0.5  # COM speed ripple, fraction of the mean
    ripple_phase: float = 0.25  # slowest instant, a fraction of a step after each touchdown
    foot_angles_deg: Optional[List[float]] = None  # null: every foot at 0 (aligned)
    samples_per_phase: int = 8
    release_cap: float = 1.0  # N
    floor: float = 0.1  # N, least-effort margin floor
    floor_cap_fraction: float = 0.9  # a sample whose max margin is lower gets this fraction of it
    speed_hz: GridConfig = field(default_factory=lambda: GridConfig(0.25, 2.0, 0.05))
    tradeoff_points: int = 21
    reference_checks: int = 4  # random samples per case checked by trust-constr, besides A-D
    t_final: float = 1.0e6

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
            raise ConfigError(f"{key}.speed_hz is an empty grid: stop {self.speed_hz.stop} < start {self.speed_hz.start}")
        for k, least in (("tradeoff_points", 2), ("samples_per_phase", 1)):
            if getattr(self, k) < least:
                raise ConfigError(f"{key}.{k} must be >= {least}; got {getattr(self, k)}")
        if self.reference_checks < 0:
            raise ConfigError(f"{key}.reference_checks must be >= 0; got {self.reference_checks}")
        if not self.t_final > 0:
            raise ConfigError(f"{key}.t_final must be > 0; got {self.t_final}")


@dataclass
class ExperimentConfig:
    name: str = "fig8"
    kind: str = "orientation_map"  # orientation_map | incline_curves | design | limit_surface | climbing_step
    incline_deg: float = 90.0
    front: GridConfig = field(default_factory=GridConfig)
    rear: GridConfig = field(default_factory=lambda: GridConfig(0.0, 180.0, 1.0))
    inclines: GridConfig = field(default_factory=lambda: GridConfig(0.0, 180.0, 1.0))
    front_deg: float = 0.0
    lateral_internal: bool = True
    check_points: int = 200
    paper_value: Optional[float] = None
    design: DesignConfig = field(default_factory=DesignConfig)
    limit_surface: LimitSurfaceConfig = field(default_factory=LimitSurfaceConfig)
    gait: GaitConfig = field(default_factory=GaitConfig)

    def __post_init__(self):
        kinds = ("orientation_map", "incline_curves", "design", "limit_surface", "climbing_step")
        if self.kind not in kinds:
            raise ConfigError(f"experiment.kind must be one of {kinds}; got {self.kind!r}")
        for k in ("front", "rear", "inclines"):
            getattr(self, k).check(f"experiment.{k}")
        if self.check_points < 0:
            raise ConfigError(f"experiment.check_points must be >= 0; got {self.check_points}")
        self.design.check("experiment.design")
        self.limit_surface.check("experiment.limit_surface")
        self.gait.check("experiment.gait")


@dataclass
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    adhesion: AdhesionConfig = field(default_factory=AdhesionConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    out_dir: Optional[str] = None
    seed: int = 0

    def __post_init__(self):
        if self.experiment.kind == "climbing_step":
            self._check_gait()
        if self.experiment.kind == "design":
            from .design_run import space_from

            # DesignSpace checks every range (and that the envelope admits a
            # layout for this robot's feet); its messages start with the field name.
            try:
                space_from(self)
            except ValueError as e:
                raise ConfigError(f"experiment.design.{e}") from None


    def _check_gait(self):
        from gecko_jax import gait

        g = self.experiment.gait
        # The library checks every number of the step (and names it); the prefix makes it a config key.
        robot = self.robot.robot()
        try:
            step = gait.trot_step(robot, **gait_step_kwargs(self, g.stride_hz, inertia=True))
            gait.check_step(robot, step, self.experiment.lateral_internal)
        except ValueError as e:
            raise ConfigError(f"experiment.gait.{e}") from None


def gait_step_kwargs(cfg: "Config", stride_hz: float, inertia: bool) -> dict:
    """Keyword arguments of ``gecko_jax.gait.trot_step`` for ``cfg.experiment.gait``."""
    g = cfg.experiment.gait
    return dict(
        pairs=tuple(tuple(int(i) for i in p) for p in g.pairs), stride_hz=float(stride_hz),
        stride_length=g.stride_length, duty_factor=g.duty_factor, preload=g.preload,
        preload_fraction=g.preload_fraction, velocity_ripple=g.velocity_ripple, ripple_phase=g.ripple_phase,
        incline_deg=cfg.experiment.incline_deg,
        foot_angles_deg=None if g.foot_angles_deg is None else np.asarray(g.foot_angles_deg, float),
        inertia=inertia, samples_per_phase=g.samples_per_phase, release_cap=g.release_cap,
    )


def validate(cfg: DictConfig) -> Config:
    """Merge a composed config into the schema and run every range check."""
    user = OmegaConf.to_container(cfg, resolve=True)
    user.pop("hydra", None)
    merged = OmegaConf.merge(OmegaConf.structured(Config), user)
    return OmegaConf.to_object(merged)


def register() -> None:
    """Store the schema as ``base_config``; ``configs/config.yaml`` lists it first in its defaults."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="base_config", node=Config)


register()
