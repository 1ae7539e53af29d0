"""The config section of the pad experiments ('pad_scaling', 'pads', 'gripper', 'tile_loss';
``sweeps/pads_run.py``), apart from ``sections.py`` (which holds the others)."""

from __future__ import annotations

from dataclasses import dataclass, field

from gecko_jax.model.pads import LOAD_MODELS

from .sections import ConfigError, GridConfig


@dataclass
class PadsConfig:
    """Pads, not points (gecko_jax.model.pads).

    Tiles are squares of ``tile_mm`` of Table I's adhesive (the adhesion group's mu and alpha*),
    each holding ``F_max`` in proportion to its area: StickyBot's foot holds Table I's F_max on
    its four 4 cm^2 toes (the paper's Fig. 2), so a tile holds ``F_max * a_tile / 16 cm^2``.
    ``elastic`` tiles draw their stiffness from a lognormal of log-sd ``stiffness_cv`` about
    ``stiffness`` (shear, normal; N/m per tile: only ratios matter), seeded by ``seed``.
    """

    load_models: list[str] = field(default_factory=lambda: list(LOAD_MODELS))
    tile_mm: float = 2.0  # tile edge, mm
    foot_area_cm2: float = 16.0  # the area over which Table I's F_max is spread (four 4 cm^2 toes)
    stiffness: list[float] = field(default_factory=lambda: [1.0e4, 1.0e4])  # N/m per tile: shear, normal
    stiffness_cv: float = 0.3  # log-sd of the tiles' stiffness (elastic): uneven contact
    seed: int = 0
    # pad_scaling: square pads of sides x sides tiles, a shear load with a pull of pull_ratio x shear.
    sides: list[int] = field(default_factory=lambda: [2, 4, 8, 16, 32, 64, 128, 200])
    pull_ratio: float = 0.2
    free_max_tiles: int = 64  # 'free' solves a tile's forces each: its load LP's nullspace form caps it
    draws: int = 8  # stiffness draws per size (elastic): the curve is their mean, the band their range
    # pads: StickyBot with pad feet of its toe layout (four toes spanning toe_spread_deg).
    inclines: GridConfig = field(default_factory=lambda: GridConfig(0.0, 180.0, 10.0))  # deg
    toe_spread_deg: float = 90.0
    toe_radius: float = 0.03  # m: foot centre to toe centre
    toe_size: list[float] = field(default_factory=lambda: [0.01, 0.04])  # m: toe width (L), length (T)
    toe_grid: list[int] = field(default_factory=lambda: [1, 4])  # tiles per toe (L, T)
    case_inclines_deg: list[float] = field(default_factory=lambda: [90.0, 135.0])  # pads.json's cases
    # gripper: two opposed pads on the faces of a plate (an edge), thickness plate_mm.
    plate_mm: float = 10.0
    gripper_pad: list[float] = field(default_factory=lambda: [0.02, 0.02])  # m (L, T)
    gripper_grid: list[int] = field(default_factory=lambda: [4, 4])
    squeeze_ratio: float = 1.0  # each tile's largest compression over its F_max (the gripper's squeeze)
    moment_preload: float = 0.5  # moments are held while pulling this fraction of the pull-out force
    # tile_loss: a pad of loss_grid tiles losing loss_fraction of them at random, loss_draws times.
    loss_grid: list[int] = field(default_factory=lambda: [10, 10])
    loss_fraction: float = 0.1
    loss_draws: int = 200
    loss_load: float = 0.8  # the load, as a fraction of the intact pad's capacity
    highs_checks: int = 3  # cases per experiment re-solved by HiGHS

    def check(self, key: str):
        bad = [m for m in self.load_models if m not in LOAD_MODELS]
        if not self.load_models or bad:
            raise ConfigError(f"{key}.load_models must list load models of {LOAD_MODELS}; got {self.load_models}")
        for name in ("tile_mm", "foot_area_cm2", "toe_radius", "plate_mm", "squeeze_ratio"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{key}.{name} must be > 0; got {getattr(self, name)}")
        if len(self.stiffness) != 2 or any(not k > 0 for k in self.stiffness):
            raise ConfigError(f"{key}.stiffness must be (shear, normal) > 0 N/m; got {self.stiffness}")
        if not 0 <= self.stiffness_cv < 2:
            raise ConfigError(f"{key}.stiffness_cv must lie in [0, 2); got {self.stiffness_cv}")
        if not self.sides or any(s < 2 for s in self.sides) or sorted(self.sides) != self.sides:
            raise ConfigError(f"{key}.sides must be increasing tile counts >= 2 per side; got {self.sides}")
        if not 0 <= self.pull_ratio < 1:
            raise ConfigError(f"{key}.pull_ratio must lie in [0, 1) (the pull over the shear); got {self.pull_ratio}")
        if self.free_max_tiles < 4 or self.draws < 1 or self.loss_draws < 2 or self.highs_checks < 0:
            raise ConfigError(f"{key}: need free_max_tiles >= 4, draws >= 1, loss_draws >= 2, highs_checks >= 0")
        self.inclines.check(f"{key}.inclines")
        if not 0 <= self.toe_spread_deg <= 180:
            raise ConfigError(f"{key}.toe_spread_deg must lie in [0, 180]; got {self.toe_spread_deg}")
        for name in ("toe_size", "gripper_pad"):
            v = getattr(self, name)
            if len(v) != 2 or any(not x > 0 for x in v):
                raise ConfigError(f"{key}.{name} must be two lengths > 0 m; got {v}")
        for name in ("toe_grid", "gripper_grid", "loss_grid"):
            v = getattr(self, name)
            if len(v) != 2 or any(int(x) < 1 for x in v):
                raise ConfigError(f"{key}.{name} must be two tile counts >= 1; got {v}")
        if not 0 < self.loss_fraction < 1:
            raise ConfigError(f"{key}.loss_fraction must lie in (0, 1); got {self.loss_fraction}")
        if not 0 <= self.moment_preload < 1:
            raise ConfigError(f"{key}.moment_preload must lie in [0, 1); got {self.moment_preload}")
        if not 0 < self.loss_load < 1:
            raise ConfigError(f"{key}.loss_load must lie in (0, 1); got {self.loss_load}")
