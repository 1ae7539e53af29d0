"""The config sections of the risk experiments ('risk', 'contingency', 'design_risk';
``sweeps/risk_run.py``), apart from ``sections.py`` (which holds the others)."""

from __future__ import annotations

from dataclasses import dataclass, field

from .sections import ConfigError, GridConfig


@dataclass
class RiskConfig:
    """Random pad strength (gecko_jax.analyses.risk and .committed; kind 'risk').

    F_max ~ N(f_max, spread * f_max) on every foot (the adhesion group's f_max; the tail is
    deterministic), at the robot's DOF defaults (``experiment.angles_deg``).
    """

    inclines_deg: list[float] = field(default_factory=lambda: [90.0, 110.0, 135.0])
    spreads: list[float] = field(default_factory=lambda: [0.0, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30])  # sd / mean
    eps: list[float] = field(default_factory=lambda: [0.01, 0.05])  # chance margins and safety factors at 1 - eps
    floor: float = 0.0  # N: a stance holds when its margin is >= floor
    samples: int = 100_000  # Monte Carlo samples per case (adaptive P(hold))
    max_safety_factor: float = 10.0  # the safety-factor search's upper end
    highs_checks: int = 3  # cases whose chance margins and Monte Carlo decisions HiGHS re-solves
    highs_samples: int = 100  # Monte Carlo samples re-decided by HiGHS per checked case
    reachbot: bool = True  # ReachBot's case (gecko_jax.model.cables.reachbot_scene) against cvxpy's log_normcdf

    def check(self, key: str):
        from gecko_jax.analyses.risk import MIN_SAMPLES

        if not self.inclines_deg or any(not -180 <= x <= 180 for x in self.inclines_deg):
            raise ConfigError(f"{key}.inclines_deg must list inclines in [-180, 180] deg; got {self.inclines_deg}")
        if not self.spreads or any(not 0 <= x < 1 for x in self.spreads):
            raise ConfigError(f"{key}.spreads must list sd / mean ratios in [0, 1); got {self.spreads}")
        if not self.eps or any(not 0 < x < 0.5 for x in self.eps):
            raise ConfigError(f"{key}.eps must list probabilities in (0, 0.5); got {self.eps}")
        if not self.floor >= 0:
            raise ConfigError(f"{key}.floor must be >= 0 N; got {self.floor}")
        if self.samples < MIN_SAMPLES:
            raise ConfigError(f"{key}.samples must be >= {MIN_SAMPLES}; got {self.samples}")
        if not self.max_safety_factor > 1:
            raise ConfigError(f"{key}.max_safety_factor must be > 1; got {self.max_safety_factor}")
        if self.highs_checks < 0 or self.highs_samples < 1:
            raise ConfigError(f"{key}: need highs_checks >= 0 and highs_samples >= 1")


@dataclass
class ContingencyConfig:
    """Contact loss, N-k (gecko_jax.analyses.risk.contingency; kind 'contingency')."""

    inclines: GridConfig = field(default_factory=lambda: GridConfig(0.0, 180.0, 15.0))  # deg
    k: list[int] = field(default_factory=lambda: [1, 2])  # contacts removed at once
    other_robots: list[str] = field(default_factory=lambda: ["hexapod"])  # configs/robot names, beside the robot
    angles: str = "best"  # best: each incline's best DOF values (intact, nominal COM); given: the DOF defaults
    best_step_deg: float = 15.0
    step: bool = True  # the climbing step's N-1 through the cycle (experiment.gait, at experiment.incline_deg)
    highs_checks: int = 4  # inclines per robot and k whose every subset HiGHS re-solves

    def check(self, key: str):
        self.inclines.check(f"{key}.inclines")
        if not (-180 <= self.inclines.start and self.inclines.stop <= 180):
            raise ConfigError(f"{key}.inclines must lie in [-180, 180] deg")
        if not self.k or any(not (isinstance(x, int) and 1 <= x <= 3) for x in self.k):
            raise ConfigError(f"{key}.k must list contact counts in [1, 3]; got {self.k}")
        if self.angles not in ("best", "given"):
            raise ConfigError(f"{key}.angles must be 'best' or 'given'; got {self.angles!r}")
        if not 0 < self.best_step_deg <= 90:
            raise ConfigError(f"{key}.best_step_deg must lie in (0, 90] deg; got {self.best_step_deg}")
        if self.highs_checks < 0:
            raise ConfigError(f"{key}.highs_checks must be >= 0; got {self.highs_checks}")


@dataclass
class DesignRiskConfig:
    """Designs that maximize the committed P(hold) (gecko_jax.analyses.design.optimize_committed; kind
    'design_risk'), against the max-margin design; the design space is experiment.design's."""

    inclines_deg: list[float] = field(default_factory=lambda: [90.0, 110.0, 135.0])
    spread: float = 0.2  # sd / mean of every foot's F_max
    margin_steps: int = 60  # Adam steps of the max-margin design (design.optimize), from StickyBot's
    steps: int = 40  # Adam steps of the P(hold) design, from the max-margin one
    learning_rate: float = 0.01
    samples: int = 100_000  # Monte Carlo samples per design and incline

    def check(self, key: str):
        from gecko_jax.analyses.risk import MIN_SAMPLES

        if not self.inclines_deg or any(not -180 <= x <= 180 for x in self.inclines_deg):
            raise ConfigError(f"{key}.inclines_deg must list inclines in [-180, 180] deg; got {self.inclines_deg}")
        if not 0 < self.spread < 1:
            raise ConfigError(f"{key}.spread must lie in (0, 1) (sd / mean); got {self.spread}")
        if self.margin_steps < 1 or self.steps < 1 or not self.learning_rate > 0:
            raise ConfigError(f"{key}: need margin_steps >= 1, steps >= 1 and learning_rate > 0")
        if self.samples < MIN_SAMPLES:
            raise ConfigError(f"{key}.samples must be >= {MIN_SAMPLES}; got {self.samples}")
