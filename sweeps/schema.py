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
class ExperimentConfig:
    name: str = "fig8"
    kind: str = "orientation_map"  # orientation_map | incline_curves | design | limit_surface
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

    def __post_init__(self):
        kinds = ("orientation_map", "incline_curves", "design", "limit_surface")
        if self.kind not in kinds:
            raise ConfigError(f"experiment.kind must be one of {kinds}; got {self.kind!r}")
        for k in ("front", "rear", "inclines"):
            getattr(self, k).check(f"experiment.{k}")
        if self.check_points < 0:
            raise ConfigError(f"experiment.check_points must be >= 0; got {self.check_points}")
        self.design.check("experiment.design")
        self.limit_surface.check("experiment.limit_surface")


@dataclass
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    adhesion: AdhesionConfig = field(default_factory=AdhesionConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    out_dir: Optional[str] = None
    seed: int = 0

    def __post_init__(self):
        if self.experiment.kind == "design":
            from .design_run import space_from

            # DesignSpace checks every range (and that the envelope admits a
            # layout for this robot's feet); its messages start with the field name.
            try:
                space_from(self)
            except ValueError as e:
                raise ConfigError(f"experiment.design.{e}") from None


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
