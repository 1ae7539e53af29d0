"""Structured configs: the schema every composed config is merged into and validated against.

A wrong type fails in OmegaConf's merge (its message names the full key); an
out-of-range value fails in ``__post_init__`` with a message naming the key.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from gecko_jax.model.robot import STICKYBOT_FOOT_POSITIONS, STICKYBOT_MASS, STICKYBOT_TAIL_POSITION
from gecko_jax.solve import BarrierSettings, Schedule

from .motion_sections import MotionConfig
from .pads_sections import PadsConfig
from .risk_sections import ContingencyConfig, DesignRiskConfig, RiskConfig
from .sections import (
    ActuationConfig,
    CapacityConfig,
    ConfigError,
    DesignConfig,
    DesignRegionConfig,
    GaitConfig,
    LimitSurfaceConfig,
    PassiveAnkleConfig,
    PreloadConfig,
    RegionConfig,
    SupportRegionConfig,
    TailStudyConfig,
    TerrainConfig,
    _axis,
)

# Defaults live in the library; the schema reads them rather than copying them.
_BARRIER = BarrierSettings()
_SCHEDULE = Schedule()

__all__ = ["Config", "ConfigError", "ExperimentConfig", "design_space", "gait_step_kwargs", "shipped_robot", "validate"]


@dataclass
class AngleDofConfig:
    """One named angle degree of freedom: the feet it drives (0-based) and their signs."""

    feet: list[int] = field(default_factory=list)
    signs: list[int] | None = None  # +1 / -1 per foot; null: all +1
    default_deg: float = 0.0  # its value wherever an experiment does not set or vary it


@dataclass
class RobotConfig:
    """A robot: contacts in the body frame (m), mass (kg) and its angle parameterization.

    ``foot_positions`` is typed loosely so that integers (``0`` for ``0.0``)
    are accepted; ``__post_init__`` converts and checks every row.
    """

    name: str = "stickybot"  # StickyBot, Table I (gecko_jax.model.robot.STICKYBOT_*)
    foot_positions: list[Any] = field(default_factory=STICKYBOT_FOOT_POSITIONS.tolist)
    mass: float = float(STICKYBOT_MASS)
    tail_position: list[float] | None = field(default_factory=STICKYBOT_TAIL_POSITION.tolist)
    # null: every foot its own DOF (phi_1 .. phi_n). A dict (not a list) so that
    # keys can be overridden; configs/robot/*.yaml name their DOFs.
    angle_dofs: dict[str, AngleDofConfig] | None = None
    angle_offsets_deg: list[float] | None = None  # per foot, deg; null: 0
    # row: the tail's F_N >= 0 counts in the margin (the paper's numbers); support: a hard row.
    tail_formulation: str = "row"
    # A robot from URDF (gecko_jax.model.urdf): foot_positions, mass and tail_position are then computed from
    # the file at posture_rad (feet and tail relative to the COM) and replace the fields above.
    urdf: str | None = None  # a path; a bare file name is looked up in configs/robot/
    feet_links: list[str] | None = None  # the foot links, in foot order (needed with urdf)
    tail_link: str | None = None  # the passive tail's contact link (null: no tail)
    posture_rad: dict[str, float] = field(default_factory=dict)  # joint -> rad (m); joints not named: 0
    effort: dict[str, float] = field(default_factory=dict)  # joint -> effort limit, N m, replacing the URDF's

    def __post_init__(self):
        from gecko_jax.model.validation import check_robot

        if self.urdf is not None:
            self._from_urdf()
        elif self.feet_links or self.tail_link or self.posture_rad or self.effort:
            raise ConfigError("robot.feet_links, tail_link, posture_rad and effort need robot.urdf")
        if self.tail_formulation not in ("row", "support"):
            raise ConfigError(
                f"robot.tail_formulation must be 'row' (a margin row) or 'support' (a hard row); "
                f"got {self.tail_formulation!r}"
            )
        rows = []
        for i, row in enumerate(self.foot_positions):
            try:
                r = [float(v) for v in row]
            except (TypeError, ValueError):
                raise ConfigError(f"robot.foot_positions[{i}] must be 3 numbers (x, y, z) in m; got {row!r}") from None
            if len(r) != 3:
                raise ConfigError(f"robot.foot_positions[{i}] must be 3 numbers (x, y, z) in m; got {row!r}")
            rows.append(r)
        self.foot_positions = rows
        # The library's messages start with the field name; the key prefix makes them config keys.
        try:
            check_robot(self.robot())
        except ValueError as e:
            raise ConfigError(f"robot.{e}") from None
        self.angle_map()

    def urdf_path(self) -> str:
        import importlib.resources

        p = os.path.expanduser(str(self.urdf))
        if os.path.isfile(p) or os.path.dirname(p):
            return os.path.abspath(p)
        return str(importlib.resources.files("gecko_sweeps.configs") / "robot" / p)

    def legged(self):
        """The :class:`gecko_jax.model.legs.LeggedRobot` of ``robot.urdf``; raises ConfigError naming the key."""
        from gecko_jax.model.urdf import load_urdf

        if self.urdf is None:
            raise ConfigError(f"robot {self.name!r} has no legs: give robot.urdf and robot.feet_links")
        if not self.feet_links:
            raise ConfigError("robot.feet_links must name the foot links of robot.urdf (at least 3)")
        try:
            return load_urdf(self.urdf_path(), list(self.feet_links), tail=self.tail_link, effort=dict(self.effort))
        except ValueError as e:
            raise ConfigError(f"robot.{e}") from None

    def posture(self, legged=None):
        """One ``(n_i,)`` array per leg (rad) from ``robot.posture_rad``; raises ConfigError naming the joint."""
        from gecko_jax.model import legs

        legged = self.legged() if legged is None else legged
        unknown = sorted(set(self.posture_rad) - set(legged.joint_names))
        if unknown:
            raise ConfigError(
                f"robot.posture_rad.{unknown[0]} is not a leg joint of {self.urdf!r}; its joints: "
                f"{', '.join(legged.joint_names)}"
            )
        q = tuple(np.array([float(self.posture_rad.get(n, 0.0)) for n in leg.joint_names]) for leg in legged.legs)
        try:
            legs.check_posture(legged, q)
        except ValueError as e:
            raise ConfigError(f"robot.posture_rad: {e}") from None
        return q

    def _from_urdf(self):
        from gecko_jax.model import legs

        legged = self.legged()
        q = self.posture(legged)
        com = np.asarray(legs.center_of_mass(legged, q))
        self.foot_positions = (np.asarray(legs.foot_positions(legged, q)) - com).tolist()
        self.mass = float(legs.total_mass(legged))
        tp = legged.tail_position
        self.tail_position = None if tp is None else (np.asarray(tp) - com).tolist()

    def robot(self):
        import gecko_jax as gj

        return gj.Robot(
            np.asarray(self.foot_positions, float),
            float(self.mass),
            None if self.tail_position is None else np.asarray(self.tail_position, float),
            self.tail_formulation,
        )

    def angle_map(self):
        """The robot's :class:`gecko_jax.AngleMap`; raises ConfigError naming the key."""
        from gecko_jax.model.robot import AngleMap

        n = len(self.foot_positions)
        offsets = self.angle_offsets_deg
        if offsets is not None and len(offsets) != n:
            raise ConfigError(f"robot.angle_offsets_deg needs one angle per foot ({n}); got {len(offsets)}")
        if self.angle_dofs is None:
            free = AngleMap.free(n)
            return AngleMap(free.names, free.dof_of_foot, free.signs, tuple(offsets or [0.0] * n), free.defaults_deg)
        dofs, defaults = {}, []
        for name, d in self.angle_dofs.items():
            key = f"robot.angle_dofs.{name}"
            signs = [1] * len(d.feet) if d.signs is None else list(d.signs)
            if len(signs) != len(d.feet):
                raise ConfigError(
                    f"{key}.signs needs one sign per foot in {key}.feet ({len(d.feet)}); got {len(signs)}"
                )
            for s in signs:
                if s not in (1, -1):
                    raise ConfigError(f"{key}.signs must be +1 or -1; got {s}")
            for f in d.feet:
                if not 0 <= f < n:
                    raise ConfigError(f"{key}.feet: foot {f} does not exist; this robot's feet are 0..{n - 1}")
            dofs[name] = list(zip(d.feet, signs, strict=False))
            defaults.append(d.default_deg)
        try:
            return AngleMap.from_dofs(n, dofs, offsets, defaults)
        except ValueError as e:
            raise ConfigError(f"robot.angle_dofs: {e}") from None


def shipped_robot(name: str, key: str = "robot") -> RobotConfig:
    """The robot of ``configs/robot/<name>.yaml`` (shipped with the package), validated.

    ``key`` is the config key that named it, for the error when no such file ships.
    """
    import importlib.resources

    path = importlib.resources.files("gecko_sweeps.configs") / "robot" / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"{key}: no robot config {name!r} in configs/robot")
    merged = OmegaConf.merge(OmegaConf.structured(RobotConfig), OmegaConf.load(str(path)))
    return OmegaConf.to_object(merged)  # pyright: ignore[reportReturnType]


@dataclass
class AdhesionConfig:
    mu: float = 1.0
    alpha_deg: float = 25.0
    f_max: float = 3.0

    def __post_init__(self):
        import gecko_jax as gj
        from gecko_jax.model.validation import check_limit

        try:
            check_limit(gj.DirectionalAdhesion(float(self.mu), float(self.alpha_deg), float(self.f_max)))
        except ValueError as e:
            raise ConfigError(f"adhesion.{e}") from None

    def limit(self):
        import gecko_jax as gj

        return gj.DirectionalAdhesion(float(self.mu), float(self.alpha_deg), float(self.f_max))


@dataclass
class SolverConfig:
    """gecko_jax.BarrierSettings (what each point computes) and gecko_jax.Schedule (how a call's
    points are solved), plus where and how to run (dtype, calls, devices, progress)."""

    dtype: str = "float64"
    t_final: float | None = None  # None: the dtype's default (2e4 float64, 5e3 float32); .inf: exact LP
    max_iter: int | None = None  # None: the dtype's default (40 float64, 80 float32)
    chunk_size: int = 2048  # points per solver call
    loop_chunk: int | None = None  # points per while_loop (Schedule.loop_points); None: cache-sized
    devices: int | None = None  # None: all jax.devices() (one host device per core)
    progress: bool = True
    precision: str | None = None  # "mixed": float32, then float64 at the points float32 flags
    warm_start: bool = _SCHEDULE.warm_start  # each point from its predecessor on the grid's last axis (smoothed mode)
    refill: bool = _SCHEDULE.refill  # one pool of slots per call (Schedule.refill): pays past ~10^6 points
    method: str = _BARRIER.method  # the exact LP's solver: "interior" or "simplex" (BarrierSettings.method)

    def __post_init__(self):
        if self.dtype not in ("float64", "float32"):
            raise ConfigError(f"solver.dtype must be 'float64' or 'float32'; got {self.dtype!r}")
        if self.precision not in (None, "mixed"):
            raise ConfigError(f"solver.precision must be null or 'mixed'; got {self.precision!r}")
        if self.precision == "mixed" and self.dtype != "float64":
            raise ConfigError(
                "solver.precision='mixed' solves in float32 and returns float64: solver.dtype must be 'float64'"
            )
        if self.devices is not None and self.devices < 1:
            raise ConfigError(f"solver.devices must be >= 1 or null (all); got {self.devices}")
        try:
            self.schedule()
        except ValueError as e:
            # The library's names, as the config's keys.
            msg = str(e).replace("Schedule.loop_points", "loop_chunk").replace("BarrierSettings.", "")
            raise ConfigError("solver." + msg.replace("Schedule.", "")) from None

    def settings(self):
        import gecko_jax as gj
        from gecko_jax.solve import check_settings

        first = "float32" if self.precision == "mixed" else self.dtype  # the dtype of the first pass
        base = gj.BarrierSettings.for_dtype(first)
        settings = gj.BarrierSettings(
            t_final=base.t_final if self.t_final is None else float(self.t_final),
            max_iter=base.max_iter if self.max_iter is None else self.max_iter,
            method=str(self.method),
        )
        check_settings(settings, first)
        return settings

    def schedule(self):
        """The :class:`gecko_jax.Schedule` of ``loop_chunk``, ``warm_start`` and ``refill``, checked
        against :meth:`settings` (raises ``ValueError`` naming the field)."""
        import gecko_jax as gj
        from gecko_jax.solve import check_schedule

        schedule = gj.Schedule(
            loop_points=None if self.loop_chunk is None else int(self.loop_chunk),
            warm_start=bool(self.warm_start),
            refill=bool(self.refill),
        )
        check_schedule(schedule, self.settings())
        return schedule


@dataclass
class ExperimentConfig:
    name: str = "fig8"
    kind: str = "orientation_map"
    incline_deg: float = 90.0  # where incline_deg is not an axis
    # Grid axes, in order: incline_deg, an angle DOF of the robot, com_dx, com_dy,
    # mass, mu, alpha_deg, f_max, tail (0/1), lateral_internal (0/1).
    # Each value: {start, stop, step}, {values: [...]}, or a plain list of values. Typed
    # loosely (converted in __post_init__) because OmegaConf cannot append a dict to a
    # Dict[str, dataclass] from the command line (`+experiment.axes.mu={values:[0.5,1]}`).
    axes: dict[str, Any] = field(default_factory=dict)
    angles_deg: dict[str, float] = field(default_factory=dict)  # DOF values (deg) where a DOF is not an axis
    rear_dof: str = "rear"  # the DOF that kinds with turns_rear (sweeps/registry.py) turn
    best_step_deg: float = 5.0  # grid step (deg) of the best rear angle search (head_down, passive_ankle)
    lateral_internal: bool = True
    check_points: int = 200
    paper_value: float | None = None
    paper_text: str | None = None
    support_region: SupportRegionConfig = field(default_factory=SupportRegionConfig)
    passive_ankle: PassiveAnkleConfig = field(default_factory=PassiveAnkleConfig)
    design: DesignConfig = field(default_factory=DesignConfig)
    limit_surface: LimitSurfaceConfig = field(default_factory=LimitSurfaceConfig)
    gait: GaitConfig = field(default_factory=GaitConfig)
    tail_study: TailStudyConfig = field(default_factory=TailStudyConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    preload: PreloadConfig = field(default_factory=PreloadConfig)
    region: RegionConfig = field(default_factory=RegionConfig)
    capacity: CapacityConfig = field(default_factory=CapacityConfig)
    design_region: DesignRegionConfig = field(default_factory=DesignRegionConfig)
    actuation: ActuationConfig = field(default_factory=ActuationConfig)
    risk: RiskConfig = field(default_factory=RiskConfig)
    contingency: ContingencyConfig = field(default_factory=ContingencyConfig)
    design_risk: DesignRiskConfig = field(default_factory=DesignRiskConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    pads: PadsConfig = field(default_factory=PadsConfig)

    def __post_init__(self):
        self.axes = {str(k): _axis(f"experiment.axes.{k}", v) for k, v in self.axes.items()}
        if self.check_points < 0:
            raise ConfigError(f"experiment.check_points must be >= 0; got {self.check_points}")
        if not 0 < self.best_step_deg <= 90:
            raise ConfigError(f"experiment.best_step_deg must lie in (0, 90] deg; got {self.best_step_deg}")
        if not -180 <= self.incline_deg <= 180:
            raise ConfigError(f"experiment.incline_deg must lie in [-180, 180] deg; got {self.incline_deg}")
        # The kind-specific sections (the fields that are configs themselves), in their order.
        for f in dataclasses.fields(self):
            section = getattr(self, f.name)
            if dataclasses.is_dataclass(section):
                section.check(f"experiment.{f.name}")

    def axis_arrays(self) -> dict:
        return {k: a.array(f"experiment.axes.{k}") for k, a in self.axes.items()}


@dataclass
class SweepConfig:
    """Where and how a grid experiment's labeled result is written (``gecko_jax.workflows.store``)."""

    store: bool = True  # write <name>.zarr block by block (resumable); false: in memory only
    # Folder of <name>.zarr. null: out_dir if set, else (shards of a multirun) the sweep dir
    # that its jobs share, else the run dir. Give it (or out_dir) to resume a killed run.
    store_dir: str | None = None
    overwrite: bool = False  # on a changed config: replace the old store (false: refuse)
    shard: int = 0  # this job evaluates the blocks b with b % num_shards == shard
    num_shards: int = 1
    block_points: int | None = None  # points per block (memory bound); null: 32 solver chunks

    def __post_init__(self):
        if self.num_shards < 1:
            raise ConfigError(f"sweep.num_shards must be >= 1; got {self.num_shards}")
        if not 0 <= self.shard < self.num_shards:
            raise ConfigError(
                f"sweep.shard must lie in [0, sweep.num_shards) = [0, {self.num_shards}); got {self.shard}"
            )
        if self.block_points is not None and self.block_points < 1:
            raise ConfigError(f"sweep.block_points must be >= 1 or null; got {self.block_points}")
        if self.num_shards > 1 and not self.store:
            raise ConfigError("sweep.num_shards > 1 needs sweep.store=true: the shards meet in the store")


@dataclass
class CompileCacheConfig:
    """JAX's persistent compilation cache, enabled by the entry points (gecko-sweep, gecko-reproduce)."""

    enabled: bool = True
    dir: str | None = None  # null: $XDG_CACHE_HOME/gecko_jax/jax (default ~/.cache/gecko_jax/jax)
    min_compile_seconds: float = 0.1  # compilations faster than this are not cached

    def path(self) -> str:
        if self.dir:
            return os.path.abspath(os.path.expanduser(self.dir))
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        return os.path.join(base, "gecko_jax", "jax")


@dataclass
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    adhesion: AdhesionConfig = field(default_factory=AdhesionConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    sweep: SweepConfig = field(default_factory=SweepConfig)
    compile_cache: CompileCacheConfig = field(default_factory=CompileCacheConfig)
    out_dir: str | None = None
    seed: int = 0

    def __post_init__(self):
        from .registry import experiment

        # The kind's Experiment (sweeps/registry.py); an unknown kind is a ConfigError naming every known one.
        # Looked up here, not in ExperimentConfig, which register() builds on import: the registry imports
        # the runner modules, which import this module. Then what the kind needs, the checks that need the
        # robot of the sections it reads, and its own checks.
        exp = experiment(self.experiment.kind)
        kind = exp.kind
        if exp.needs_legs and self.robot.urdf is None:
            raise ConfigError(
                f"experiment={kind} needs a robot with legs (robot.urdf and robot.feet_links), e.g. "
                f"robot=stickybot_legs; robot {self.robot.name!r} has foot coordinates only"
            )
        if exp.needs_tail and self.robot.tail_position is None:
            raise ConfigError(f"experiment={kind} needs a robot with a tail; robot {self.robot.name!r} has none")
        if exp.turns_rear:
            names = self.angle_map().names
            if self.experiment.rear_dof not in names:
                raise ConfigError(
                    f"experiment.rear_dof: {self.experiment.rear_dof!r} is not an angle DOF of robot "
                    f"{self.robot.name!r}; its DOFs: {', '.join(names)}"
                )
        if exp.grid:
            self._check_grid()
        if "support_region" in exp.sections:
            s = self.experiment.support_region
            s.com_axes(self.robot.robot(), "experiment.support_region")
            bad = [x for x in s.inclines_deg if not -180 <= x <= 180]
            if bad:
                raise ConfigError(f"experiment.support_region.inclines_deg must lie in [-180, 180]; got {bad[0]}")
        if "gait" in exp.sections:
            self._check_gait()
        if "capacity" in exp.sections:
            dof = self.experiment.capacity.tool_dof
            if dof not in self.angle_map().names:
                raise ConfigError(
                    f"experiment.capacity.tool_dof: {dof!r} is not an angle DOF of robot {self.robot.name!r}; "
                    f"its DOFs: {', '.join(self.angle_map().names)}"
                )
        if "design" in exp.sections:
            # DesignSpace checks every range (and that the envelope admits a
            # layout for this robot's feet); its messages start with the field name.
            try:
                design_space(self)
            except ValueError as e:
                raise ConfigError(f"experiment.design.{e}") from None
        if exp.check is not None:
            exp.check(self)

    def angle_map(self):
        """The robot's angle map with ``experiment.angles_deg`` as the DOF defaults."""
        import dataclasses as dc

        am = self.robot.angle_map()
        unknown = sorted(set(self.experiment.angles_deg) - set(am.names))
        if unknown:
            raise ConfigError(
                f"experiment.angles_deg.{unknown[0]} is not an angle DOF of robot "
                f"{self.robot.name!r}; its DOFs: {', '.join(am.names)}"
            )
        defaults = tuple(
            float(self.experiment.angles_deg.get(k, d)) for k, d in zip(am.names, am.defaults_deg, strict=False)
        )
        return dc.replace(am, defaults_deg=defaults)

    def _check_grid(self):
        from gecko_jax.workflows.sweeps import GridSpec

        e = self.experiment
        am = self.angle_map()
        try:
            GridSpec(
                self.robot.robot(),
                self.adhesion.limit(),
                e.axis_arrays(),
                angle_map=am,
                incline_deg=e.incline_deg,
                lateral_internal=e.lateral_internal,
            )
        except ValueError as err:
            raise ConfigError(f"experiment.{err}") from None

    def _check_gait(self):
        from gecko_jax.analyses import gait

        g = self.experiment.gait
        # The library checks every number of the step (and names it); the prefix makes it a config key.
        robot = self.robot.robot()
        try:
            step = gait.trot_step(robot, **gait_step_kwargs(self, g.stride_hz, inertia=True))
            gait.check_step(robot, step, self.experiment.lateral_internal)
        except ValueError as e:
            raise ConfigError(f"experiment.gait.{e}") from None


def design_space(cfg: Config):
    """The :class:`~gecko_jax.analyses.design.DesignSpace` of ``cfg.experiment.design`` for ``cfg.robot``
    (any foot count)."""
    from gecko_jax.analyses import design as D

    dc = cfg.experiment.design
    fp = np.asarray(cfg.robot.foot_positions, float)
    tail = cfg.robot.tail_position
    return D.DesignSpace(
        inclines_deg=tuple(float(x) for x in dc.inclines_deg),
        n_feet=len(fp),
        mirror=dc.mirror_symmetric,
        envelope=tuple(dc.envelope),
        min_spacing=dc.min_spacing,
        alpha_range=tuple(dc.alpha_range),
        # A robot without a tail keeps none: the study does not add one.
        tail_range=tuple(dc.tail_range) if (dc.optimize_tail and tail is not None) else None,
        tail_fixed=None if tail is None else tuple(tail),
        body_height=-float(fp[0, 2]),
        mass=cfg.robot.mass,
        mu=cfg.adhesion.mu,
        f_max=cfg.adhesion.f_max,
        lateral_internal=dc.lateral_internal,
        temperature=dc.temperature,
    )


def gait_step_kwargs(cfg: Config, stride_hz: float, inertia: bool) -> dict:
    """Keyword arguments of ``gecko_jax.analyses.gait.trot_step`` for ``cfg.experiment.gait``."""
    g = cfg.experiment.gait
    return dict(
        pairs=tuple(tuple(int(i) for i in p) for p in g.pairs),
        stride_hz=float(stride_hz),
        **g.stride(),
        incline_deg=cfg.experiment.incline_deg,
        foot_angles_deg=None if g.foot_angles_deg is None else np.asarray(g.foot_angles_deg, float),
        inertia=inertia,
        samples_per_phase=g.samples_per_phase,
        release_cap=g.release_cap,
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
