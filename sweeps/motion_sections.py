"""The config sections of the moving-body experiments ('accel', 'transition', 'yaw_turn';
``sweeps/motion_run.py``), apart from ``sections.py`` (which holds the others)."""

from __future__ import annotations

from dataclasses import dataclass, field

from .sections import ConfigError, GridConfig


@dataclass
class MotionConfig:
    """A moving StickyBot (gecko_jax.analyses.motion): its accelerations, transitions and turns.

    The body's inertia is the URDF's (its links at the zero posture, ``gecko_jax.model.urdf.
    urdf_inertia``) where the robot has one, else ``inertia_box`` (a uniform box of the robot's mass,
    edge lengths in m: an assumption, the paper gives none). Paths are sampled on ``grid_points`` points; the speed
    profile is TOPP-RA's on the certified polygons of ``(sddot, sdot^2)`` within ``|sddot| <=
    u_max`` and ``sdot^2 <= x_max`` (1/s^2).
    """

    floor: float = 0.1  # N: the margin every point must keep
    inclines: GridConfig = field(default_factory=lambda: GridConfig(0.0, 180.0, 15.0))  # deg, accel curves
    slice_inclines_deg: list[float] = field(default_factory=lambda: [90.0, 135.0])  # accel: slices and balls
    inertia_box: list[float] = field(default_factory=lambda: [0.16, 0.40, 0.04])  # m (X, Y, Z)
    grid_points: int = 41
    radius: float = 0.25  # m: the COM's arc about a transition's edge
    turn_deg: float = 90.0  # yaw_turn: the turn in place on the wall
    step_speed: float = 0.06  # m/s: the climbing step's speed (Fig. 11), the constant-speed comparison
    u_max: float = 400.0
    x_max: float = 400.0
    directions: int = 32  # the duration's lower bound: outer polygons of this many directions
    highs_checks: int = 3  # cases re-solved by HiGHS

    def check(self, key: str):
        if not self.floor >= 0:
            raise ConfigError(f"{key}.floor must be >= 0 N; got {self.floor}")
        self.inclines.check(f"{key}.inclines")
        if any(not -180 <= x <= 180 for x in self.slice_inclines_deg):
            raise ConfigError(f"{key}.slice_inclines_deg must lie in [-180, 180] deg; got {self.slice_inclines_deg}")
        if len(self.inertia_box) != 3 or any(not x > 0 for x in self.inertia_box):
            raise ConfigError(f"{key}.inertia_box must be three edge lengths > 0 m; got {self.inertia_box}")
        if self.grid_points < 2:
            raise ConfigError(f"{key}.grid_points must be >= 2; got {self.grid_points}")
        if not self.radius > 0:
            raise ConfigError(f"{key}.radius must be > 0 m; got {self.radius}")
        if not 0 < self.turn_deg <= 360:
            raise ConfigError(f"{key}.turn_deg must lie in (0, 360] deg; got {self.turn_deg}")
        for name in ("step_speed", "u_max", "x_max"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{key}.{name} must be > 0; got {getattr(self, name)}")
        if self.directions < 8 or self.highs_checks < 0:
            raise ConfigError(f"{key}: need directions >= 8 and highs_checks >= 0")
