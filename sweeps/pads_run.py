"""Experiment kinds 'pad_scaling', 'pads', 'gripper' and 'tile_loss' (gecko_jax.model.pads): pads, not points.

Each merges its cases, curves and statement into ``pads.json`` (``{"cases", "curves",
"summaries"}``, docs/pads.md), draws ``<name>.png`` (``pad_feet.png`` for 'pads') and redraws
``pads.png``, the four side by side, from the merged file.

* 'pad_scaling': one square pad of Table I tiles under a shear with a small pull, its side from
  2 to 200 tiles (4 decades of area): the largest load per area against area for each load
  model, with the power law fitted beside Hawkes et al.'s (2015) A^-1/4 and A^-1/50.
* 'pads': StickyBot with pad feet of its toe layout (four toes over 90 deg) against point feet:
  the margin against incline, rear feet aligned and reversed, each load model.
* 'gripper': two opposed pads on the faces of a plate (an edge), adhesive and microspine tiles:
  the largest pull-out force and moments, against the same adhesive as two point contacts.
* 'tile_loss': a pad losing a fraction of its tiles at random: the capacity kept and the margin
  at a fixed load, elastic against shared.
"""

from __future__ import annotations

import os

import numpy as np
from tqdm.auto import tqdm

from .common import grid_points, json_number, merge_into_json, summary_of, to_numpy
from .registry import Experiment
from .schema import Config

PADS_FILE = "pads.json"
#: Hawkes, Eason, Christensen and Cutkosky (J. R. Soc. Interface 12: 20140675, 2015): the largest
#: shear stress against pad area, A^exponent, for the gecko's own feet and for their tendon-based
#: load-sharing mechanism.
HAWKES_EXPONENTS = {"gecko": -0.25, "tendon": -0.02}


def _exact():
    import gecko_jax as gj

    return gj.BarrierSettings.exact()


def _write(cfg: Config, out_dirs, cases, curves, statement, plot_one):
    from gecko_jax.workflows import plotting

    name = cfg.experiment.name
    for d in out_dirs:
        data = merge_into_json(
            os.path.join(d, PADS_FILE), name, cases, curves, statement, lambda c: c["name"].startswith(name + "_")
        )
        # 'pads' draws pad_feet.png: pads.png is the overview of the four.
        own = "pad_feet" if name == "pads" else name
        plot_one(curves, os.path.join(d, f"{own}.png"), title=f"{name} ({cfg.robot.name})")
        plotting.plot_pads_overview(data["curves"], os.path.join(d, "pads.png"))


def _tile_limit(cfg: Config, area_m2: float, fn_ratio: float | None = None, spine: bool = False):
    """Table I's adhesive (or a microspine) on one tile: F_max in proportion to its area."""
    import gecko_jax as gj

    p = cfg.experiment.pads
    adh = cfg.adhesion.limit()
    f = float(adh.f_max) * area_m2 / (p.foot_area_cm2 * 1e-4)
    fn = None if fn_ratio is None else fn_ratio * f
    if spine:
        return gj.Microspine(f_max=f, fn_max=fn)
    return gj.DirectionalAdhesion(mu=float(adh.mu), alpha_deg=float(adh.alpha_deg), f_max=f, fn_max=fn)


def _stiffness(cfg: Config, n: int, rng) -> np.ndarray:
    """``(n, 2)`` per-tile (shear, normal) stiffness: a lognormal factor of log-sd ``stiffness_cv`` (one per
    tile, both directions: a tile in better contact is stiffer both ways), mean 1."""
    p = cfg.experiment.pads
    cv = p.stiffness_cv
    factor = np.exp(cv * rng.standard_normal((n, 1)) - 0.5 * cv * cv)
    return factor * np.asarray(p.stiffness, float)


def _pad_case(name, scene, pad_list, sol, **extra):
    """One unbatched scene's case: its scene (pads as pads), exact margin, gap and every pad's tile forces."""
    from gecko_jax.model import pads

    return dict(
        name=name,
        scene=pads.pad_scene_to_dict(scene, pad_list),
        margin=json_number(float(sol.lower)),
        gap_bound=json_number(float(sol.upper) - float(sol.lower)),
        converged=bool(sol.converged),
        tile_forces={p.name: np.asarray(pads.pad_tile_forces(scene, sol, p), float).tolist() for p in pad_list},
        **extra,
    )


def _one_pad_scene(pad):
    """A scene of one pad alone, its point at the COM: its wrench is the load (a shared pad carries no
    moment of its own about its tiles' centroid, so the scene keeps the force rows alone)."""
    from gecko_jax.model import scene as sc

    rows = (0, 1, 2) if pad.load_model == "shared" else sc.WRENCH_ROWS
    return sc.Scene(pad.contacts(), np.array([0.0, 0.0, -1.0]), 1e-6, rows)


def _capacities(scenes, direction, cap):
    """The largest load ``t`` (N) along ``direction`` (the force the pad supplies, pad frame) at a zero
    floor, per scene of a batch (``load_capacity``, one compilation per structure)."""
    import jax.numpy as jnp

    from gecko_jax.analyses import capacity
    from gecko_jax.model import scene as sc

    b = sc.batch_shape(scenes)
    rows = np.asarray(scenes.wrench_rows)
    beta = np.concatenate([np.asarray(direction, float), np.zeros(3)])[rows]
    beta = jnp.broadcast_to(jnp.asarray(beta), b + (1, len(rows)))
    sol = capacity.load_capacity(scenes, beta, jnp.zeros(b), float(cap), jnp.float64)
    return to_numpy(sol)


def _load_direction(pull_ratio):
    d = np.array([0.0, 1.0, -float(pull_ratio)])  # the surface's force on the pad: +T shear, a pull
    return d / np.linalg.norm(d)


# ----------------------------------------------------------------------------
# 'pad_scaling'.


def run_pad_scaling(cfg: Config, out_dirs):
    from gecko_jax.model import pads
    from gecko_jax.model import scene as sc
    from gecko_jax.solve import reference
    from gecko_jax.workflows import plotting

    p = cfg.experiment.pads
    a_t = (p.tile_mm * 1e-3) ** 2
    lim = _tile_limit(cfg, a_t)
    f_tile = float(lim.f_max)
    d = _load_direction(p.pull_ratio)
    rng = np.random.default_rng(p.seed)
    areas, stress, band, checks = [], {m: [] for m in p.load_models}, [], []
    draws_kpa: dict = {m: [] for m in p.load_models}  # each size's values, draw by draw
    cases = []
    for side in tqdm(p.sides, desc="pad_scaling", leave=False):
        n = side * side
        size = (side * p.tile_mm * 1e-3,) * 2
        areas.append(n * a_t)
        cap = 2.0 * n * f_tile
        for m in p.load_models:
            if m == "free" and n > p.free_max_tiles:
                stress[m].append(None)
                draws_kpa[m].append([])
                continue
            draws = p.draws if m == "elastic" else 1
            pad_list = [
                pads.tiled_pad(lim, size, (side, side), load_model=m, stiffness=_stiffness(cfg, n, rng), name="pad")
                for _ in range(draws)
            ]
            scenes = (
                sc.stack_scenes([_one_pad_scene(q) for q in pad_list]) if draws > 1 else _one_pad_scene(pad_list[0])
            )
            sol = _capacities(scenes, d, cap)
            v = np.atleast_1d(np.where(sol.converged & ~sol.unbounded, sol.value, np.nan))
            per_area = v / (n * a_t) / 1e3  # kPa
            stress[m].append(float(np.mean(per_area)))
            draws_kpa[m].append(per_area.tolist())
            if m == "elastic":
                band.append([float(np.min(per_area)), float(np.max(per_area))])
            if len(checks) < p.highs_checks * len(p.load_models) and n <= 64:
                ref = reference.lp_load(
                    _one_pad_scene(pad_list[0]), [np.concatenate([d, np.zeros(3)])], [1.0], [(None, cap)]
                ).value
                checks.append(abs(float(v[0]) - ref) / max(1.0, abs(ref)))
            if n <= p.free_max_tiles:
                # The capacity's own scene (the pad alone, its tiny weight), so the file re-derives it.
                import gecko_jax as gj

                one = _one_pad_scene(pad_list[0])
                msol = to_numpy(gj.solve_scene(one, settings=_exact()))
                case = _pad_case(f"{cfg.experiment.name}_{m}_{side}x{side}", one, pad_list[:1], msol)
                case.update(
                    capacity_N=json_number(float(v[0])), direction=d.tolist(), cap_N=cap, area_cm2=n * a_t * 1e4
                )
                cases.append(case)
    A = np.asarray(areas)
    exps = {}
    for m, ys in stress.items():
        ok = np.array([y is not None and np.isfinite(y) for y in ys])
        if ok.sum() >= 2:
            y = np.array([float(v) for v, k in zip(ys, ok, strict=True) if k])
            exps[m] = float(np.polyfit(np.log(A[ok]), np.log(y), 1)[0])
    decades = float(np.log10(A[-1] / A[0]))
    curves = dict(
        area_cm2=(A * 1e4).tolist(),
        stress_kpa=stress,
        stress_kpa_draws=draws_kpa,
        elastic_band=band,
        # The sizes above free_max_tiles have no case (up to 40,000 tiles): each is the pad
        # tiled_pad(tile, (side * tile_mm,) * 2, (side, side)) of these rows, its stiffness drawn
        # by numpy's default_rng(seed), size by size and model by model in this order.
        tile=dict(rows=np.asarray(lim.rows(xp=np)[0]).tolist(), p=np.asarray(lim.rows(xp=np)[1]).tolist()),
        sides=list(p.sides),
        direction=d.tolist(),
        seed=p.seed,
        exponent=exps,
        hawkes=HAWKES_EXPONENTS,
        decades=decades,
        tile_mm=p.tile_mm,
        stiffness_cv=p.stiffness_cv,
        pull_ratio=p.pull_ratio,
        highs_worst_relative=max(checks) if checks else None,
    )
    parts = ", ".join(f"{m} A^{e:+.3f}" for m, e in exps.items())
    statement = (
        f"pad_scaling: the largest shear (pull {p.pull_ratio:g} x shear) per area over {decades:.1f} decades of area "
        f"({A[0] * 1e4:.3g}-{A[-1] * 1e4:.3g} cm^2): {parts}; Hawkes et al. 2015: gecko A^-1/4, tendon A^-1/50. "
        f"Tile stiffness scatter (log-sd {p.stiffness_cv:g}) is what shrinks the elastic pad's share; a rigid "
        "backing under a centred load has no shear lag"
    )
    _write(cfg, out_dirs, cases, curves, statement, plotting.plot_pad_scaling)
    return summary_of(cfg, statement=statement, exponents=exps)


# ----------------------------------------------------------------------------
# 'pads'.


def _foot_pads(cfg: Config, scene, load_model):
    """StickyBot's feet of ``scene`` (the contacts named foot*) as toe pads at their positions and frames."""
    from gecko_jax.model import pads

    p = cfg.experiment.pads
    n_tiles = 4 * int(p.toe_grid[0]) * int(p.toe_grid[1])
    lim = _tile_limit(cfg, float(cfg.experiment.pads.foot_area_cm2) * 1e-4 / n_tiles)
    out = []
    for c in scene.contacts:
        if not c.name.startswith("foot"):
            continue
        out.append(
            pads.toe_pad(
                lim,
                spread_deg=p.toe_spread_deg,
                radius=p.toe_radius,
                toe_size=tuple(p.toe_size),
                toe_grid=tuple(p.toe_grid),
                position=np.asarray(c.position, float),
                rotation=np.asarray(c.rotation, float).reshape(-1, 3, 3)[0],
                load_model=load_model,
                stiffness=np.asarray(p.stiffness, float),  # uniform: the toe layout's effect alone
                name=c.name,
            )
        )
    return out, float(lim.f_max)


def run_pads(cfg: Config, out_dirs):
    import gecko_jax as gj
    from gecko_jax.model import scene as sc
    from gecko_jax.solve import reference
    from gecko_jax.workflows import plotting

    p = cfg.experiment.pads
    robot, adh = cfg.robot.robot(), cfg.adhesion.limit()
    inclines = grid_points(p.inclines)
    am = cfg.angle_map()
    # Every incline's scene is a case's scene with its gravity_body (the contacts do not change).
    curves = dict(inclines_deg=inclines.tolist(), margin={}, normalized={}, max_incline={})
    cases, worst, n_checked = [], 0.0, 0
    g = sc.gravity_from_incline(np.deg2rad(inclines))
    curves["gravity_body"] = np.asarray(g, float).tolist()
    for rear, value in (("aligned", 0.0), ("reversed", 180.0)):
        angles = am.angles({cfg.experiment.rear_dof: value})
        point = to_numpy(sc.from_robot(robot, adh, 90.0, angles, lateral_internal=True, tail="support"))
        models = [("point", None)] + [(m, m) for m in p.load_models]
        for label, m in models:
            if m is None:
                scene, pad_list, f_el = point.replace(gravity=np.asarray(g)), [], float(adh.f_max)
            else:
                pad_list, f_el = _foot_pads(cfg, point, m)
                others = tuple(c for c in point.contacts if not c.name.startswith("foot"))
                cs = sum((q.contacts() for q in pad_list), ()) + others
                scene = sc.Scene(cs, np.asarray(g), point.mass)
            sol = to_numpy(gj.solve_scene(scene, settings=_exact()))
            d = np.where(sol.converged, sol.lower, np.nan)
            key = f"{label}_{rear}"
            curves["margin"][key] = [json_number(x) for x in d]
            curves["normalized"][key] = [json_number(x / f_el) for x in d]
            fails = np.nonzero(~(d >= 0))[0]  # nan (not converged) counts as a failure
            # The first crossing of zero, linear between grid inclines (the last incline if none fails).
            i0 = int(fails[0]) if len(fails) else None
            if i0 is None:
                crossing = float(inclines[-1])
            elif i0 == 0 or not np.isfinite(d[i0]):
                crossing = None if i0 == 0 else float(inclines[i0 - 1])
            else:
                crossing = float(inclines[i0 - 1] + (inclines[i0] - inclines[i0 - 1]) * d[i0 - 1] / (d[i0 - 1] - d[i0]))
            curves["max_incline"][key] = crossing
            for inc in p.case_inclines_deg:
                i = int(np.argmin(np.abs(inclines - inc)))
                one = to_numpy(sc.take(sc.broadcast_flat(scene, (len(inclines),)), i))
                s1 = sc.take(sol, i)
                case = _pad_case(f"{cfg.experiment.name}_{key}_{inclines[i]:g}", one, pad_list, s1)
                case.update(incline_deg=float(inclines[i]), rear=rear, load_model=label, element_f_max=f_el)
                cases.append(case)
                if n_checked < p.highs_checks * 8:
                    ref = reference.lp_scene(one).margin
                    n_checked += 1
                    if np.isfinite(ref) and case["margin"] is not None:
                        worst = max(worst, abs(ref - case["margin"]))
                        case["highs"] = ref
    curves["highs_worst_N"] = worst
    mi = curves["max_incline"]
    parts = "; ".join(
        f"{rear}: point {_deg(mi[f'point_{rear}'])}, "
        + ", ".join(f"{m} {_deg(mi[f'{m}_{rear}'])}" for m in p.load_models)
        for rear in ("aligned", "reversed")
    )
    statement = (
        f"pads: StickyBot's largest incline held (deg) with point feet and with pad feet of four toes over "
        f"{p.toe_spread_deg:g} deg ({4 * p.toe_grid[0] * p.toe_grid[1]} tiles a foot): {parts}"
    )
    _write(cfg, out_dirs, cases, curves, statement, plotting.plot_pad_feet)
    return summary_of(cfg, statement=statement, max_incline=mi)


# ----------------------------------------------------------------------------
# 'gripper'.

_GRIP_LOADS = {
    "pull_out_N": np.array([0.0, -1.0, 0.0, 0.0, 0.0, 0.0]),  # the contacts resist a pull along +y
    "moment_x_Nm": np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0]),  # about the faces' normal: twist
    "moment_y_Nm": np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0]),  # about the pull axis
    "moment_z_Nm": np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),  # about the edge
}


def _gripper_scene(cfg: Config, spine: bool, model):
    """Two pads on the faces ``x = +-h`` of a plate below the gripper's COM, loaded along -y (T)."""
    import gecko_jax as gj
    from gecko_jax.model import pads
    from gecko_jax.model import scene as sc

    p = cfg.experiment.pads
    h = 0.5e-3 * p.plate_mm
    nx, ny = (int(v) for v in p.gripper_grid)
    size = tuple(float(v) for v in p.gripper_pad)
    n = nx * ny
    lim = _tile_limit(cfg, size[0] * size[1] / n, p.squeeze_ratio, spine)
    pad_list, cs = [], []
    for j, sgn in enumerate((1.0, -1.0)):
        R = np.asarray(sc.frame_from_normal(np.array([sgn, 0.0, 0.0]), np.array([0.0, -1.0, 0.0])))
        pos = np.array([sgn * h, 0.0, 0.0])  # the COM midway between the jaws
        if model == "point":
            f = float(lim.f_max) * n
            whole = (
                gj.Microspine(f_max=f, fn_max=p.squeeze_ratio * f)
                if spine
                else gj.DirectionalAdhesion(
                    mu=float(lim.mu), alpha_deg=float(lim.alpha_deg), f_max=f, fn_max=p.squeeze_ratio * f
                )
            )
            cs.append(sc.contact(whole, pos, R, name=f"jaw{j}"))
        else:
            q = pads.tiled_pad(
                lim,
                size,
                (nx, ny),
                position=pos,
                rotation=R,
                load_model=model,
                name=f"jaw{j}",
                stiffness=np.asarray(p.stiffness, float),
            )
            pad_list.append(q)
            cs.extend(q.contacts())
    # Two point jaws (or shared pads: no moment of their own) on the x axis cannot twist about it: its
    # row reads 0 = 0 and is dropped.
    rows = (0, 1, 2, 4, 5) if model in ("point", "shared") else sc.WRENCH_ROWS
    # The gripper's own (small) weight hangs along the pull-out axis (+y): what the jaws resist.
    return sc.Scene(tuple(cs), np.array([0.0, 1.0, 0.0]), 1e-6, rows), pad_list, float(lim.f_max) * n


def run_gripper(cfg: Config, out_dirs):
    import jax.numpy as jnp

    import gecko_jax as gj
    from gecko_jax.analyses import capacity
    from gecko_jax.model import scene as sc
    from gecko_jax.solve import reference
    from gecko_jax.workflows import plotting

    p = cfg.experiment.pads
    table, cases, worst = {}, [], 0.0
    for spine in (False, True):
        tile = "microspine" if spine else "adhesive"
        for model in ["point"] + list(p.load_models):
            scene, pad_list, f_pad = _gripper_scene(cfg, spine, model)
            cap = 100.0 * f_pad
            row, pull = {}, np.nan  # pull-out first (_GRIP_LOADS' order): the moments' preload
            for load, w in _GRIP_LOADS.items():
                rows = list(scene.wrench_rows)
                if any(w[r] != 0 for r in range(6) if r not in rows):
                    row[load] = 0.0  # the jaws cannot supply it at all
                    continue
                # Moments while the jaws hold a pull of moment_preload x their pull-out force (their weight).
                held = scene if load == "pull_out_N" else scene.replace(mass=p.moment_preload * pull / sc.GRAVITY)
                beta = jnp.asarray(w[rows])[None]
                sol = to_numpy(capacity.load_capacity(held, beta, jnp.zeros(()), cap, jnp.float64))
                v = float(sol.value) if bool(sol.converged) and not bool(sol.unbounded) else None
                row[load] = v
                if load == "pull_out_N":
                    pull = v if v is not None else np.nan
                ref = reference.lp_load(held, [w], [1.0], [(None, cap)]).value
                if v is not None and np.isfinite(ref):
                    worst = max(worst, abs(v - ref) / max(1.0, abs(ref)))
            if np.isfinite(pull):
                # The case holds the moments' scene (the preload as its weight); the pull-out's is the same
                # scene with pull_out_mass_kg: each value re-derives from the file with its wrench.
                held = scene.replace(mass=p.moment_preload * pull / sc.GRAVITY)
                msol = to_numpy(gj.solve_scene(held, settings=_exact()))
                case = _pad_case(
                    f"{cfg.experiment.name}_{tile}_{model}", held, pad_list, msol, pull_N=p.moment_preload * pull
                )
                case.update(
                    capacities=row,
                    wrenches={k: w.tolist() for k, w in _GRIP_LOADS.items()},
                    pull_out_mass_kg=float(np.asarray(scene.mass)),
                    cap=cap,
                )
                cases.append(case)
            table[f"{tile}_{model}"] = row
    curves = dict(
        table=table,
        highs_worst_relative=worst,
        plate_mm=p.plate_mm,
        pad_m=list(p.gripper_pad),
        grid=list(p.gripper_grid),
        squeeze_ratio=p.squeeze_ratio,
        moment_preload=p.moment_preload,
    )
    t = table
    statement = (
        "gripper: two opposed jaws on a plate's faces, pull-out force (N) / twist about the faces' normal (N m) "
        f"holding {p.moment_preload:g} of the pull-out: "
        + "; ".join(f"{k.replace('_', ' ')} {_fmt(v['pull_out_N'])} / {_fmt(v['moment_x_Nm'])}" for k, v in t.items())
    )
    _write(cfg, out_dirs, cases, curves, statement, plotting.plot_gripper)
    return summary_of(cfg, statement=statement, table=table)


def _deg(v):
    return "none" if v is None else f"{v:.1f}"


def _fmt(v):
    return "unbounded" if v is None else f"{v:.3g}"


# ----------------------------------------------------------------------------
# 'tile_loss'.


def run_tile_loss(cfg: Config, out_dirs):
    import gecko_jax as gj
    from gecko_jax.model import pads
    from gecko_jax.model import scene as sc
    from gecko_jax.workflows import plotting

    p = cfg.experiment.pads
    nx, ny = (int(v) for v in p.loss_grid)
    n = nx * ny
    a_t = (p.tile_mm * 1e-3) ** 2
    lim = _tile_limit(cfg, a_t)
    size = (nx * p.tile_mm * 1e-3, ny * p.tile_mm * 1e-3)
    d = _load_direction(p.pull_ratio)
    k = int(round(p.loss_fraction * n))
    rng = np.random.default_rng(p.seed)
    lost = [np.sort(rng.choice(n, k, replace=False)) for _ in range(p.loss_draws)]
    stiff = np.asarray(p.stiffness, float)
    # Each draw re-derives from the file: the intact pad (intact_pad), its lost tile indices, the load
    # direction (pads_run._tile_loss_pad rebuilds the damaged pad: the rigid backing keeps its point, the
    # tendon's is the surviving centroid; the pad alone at the COM, load_N along direction for the margin).
    curves = dict(
        n_tiles=n,
        lost=k,
        draws=p.loss_draws,
        kept={},
        margin={},
        intact={},
        intact_pad={},
        lost_tiles=[idx.tolist() for idx in lost],
        direction=d.tolist(),
        load_fraction=p.loss_load,
    )
    cases = []
    for m in [x for x in p.load_models if x != "free"]:
        intact = pads.tiled_pad(lim, size, (nx, ny), load_model=m, stiffness=stiff, name="pad")
        c0 = float(_capacities(_one_pad_scene(intact), d, 2.0 * n * float(lim.f_max)).value)
        damaged = [_tile_loss_pad(intact, idx) for idx in lost]
        scenes = sc.stack_scenes([_shift_to_com(q) for q in damaged])
        sol = _capacities(scenes, d, 2.0 * n * float(lim.f_max))
        kept = np.where(sol.converged, sol.value, np.nan) / c0
        load = p.loss_load * c0
        held = scenes.replace(
            gravity=np.broadcast_to(-d, (p.loss_draws, 3)), mass=np.full(p.loss_draws, load / sc.GRAVITY)
        )
        ms = to_numpy(gj.solve_scene(held, settings=_exact()))
        margin = np.where(ms.converged, ms.lower, np.nan)
        one = _shift_to_com(intact).replace(gravity=-d, mass=load / sc.GRAVITY)
        s0 = to_numpy(gj.solve_scene(one, settings=_exact()))
        curves["kept"][m] = kept.tolist()
        curves["margin"][m] = margin.tolist()
        curves["intact"][m] = dict(capacity_N=c0, margin_N=float(s0.lower))
        curves["intact_pad"][m] = pads.pad_to_dict(intact)
        worst = int(np.nanargmin(margin))
        cases.append(
            _pad_case(
                f"{cfg.experiment.name}_{m}_worst",
                sc.take(sc.broadcast_flat(held, (p.loss_draws,)), worst),
                [_shift_to_com_pad(damaged[worst])],
                sc.take(ms, worst),
                lost=lost[worst].tolist(),
                load_N=load,
            )
        )
    parts = "; ".join(
        f"{m}: capacity kept {np.nanmin(v):.3f}-{np.nanmax(v):.3f} (median {np.nanmedian(v):.3f}), margin at "
        f"{p.loss_load:g} of the intact capacity {np.nanmin(curves['margin'][m]):.3g}-"
        f"{np.nanmax(curves['margin'][m]):.3g} N (intact {curves['intact'][m]['margin_N']:.3g} N)"
        for m, v in curves["kept"].items()
    )
    share = 1.0 - k / n
    extra = {m: share - float(np.nanmin(v)) for m, v in curves["kept"].items()}
    curves["extra_loss"] = extra
    statement = (
        f"tile_loss: a {nx}x{ny}-tile pad losing {k} tiles at random ({p.loss_draws} draws): {parts}. "
        f"No draw fails catastrophically (Hawkes et al. 2015); beyond the lost tiles' share ({share:.2f} kept) "
        + ", ".join(f"{m} loses up to {max(e, 0.0):.3f} more" for m, e in extra.items())
        + " (a rigid backing's load shifts to the side the lost tiles leave)"
    )
    _write(cfg, out_dirs, cases, curves, statement, plotting.plot_tile_loss)
    return summary_of(cfg, statement=statement)


def _tile_loss_pad(intact, lost):
    """``intact`` without the tiles ``lost``. A rigid backing (elastic) keeps its attachment, the intact
    pad's point; an ideal tendon's resultant (shared) passes through the surviving tiles' centroid (it
    carries no moment), which becomes the pad's point."""
    keep = np.setdiff1d(np.arange(intact.n_tiles), lost)
    x = np.asarray(intact.tile_positions)[keep]
    return intact.replace(
        position=np.asarray(intact.position) if intact.load_model == "elastic" else x.mean(0),
        tile_positions=x,
        **{f: np.asarray(getattr(intact, f))[keep] for f in ("tile_rotations", "A", "p", "stiffness")},
    )


def _shift_to_com_pad(pad):
    """The pad moved so that its point is the body frame's origin (the COM): a pad alone carries the load there."""
    off = np.asarray(pad.position, float)
    return pad.replace(position=off - off, tile_positions=np.asarray(pad.tile_positions) - off)


def _shift_to_com(pad):
    return _one_pad_scene(_shift_to_com_pad(pad))


EXPERIMENTS = (
    Experiment("pad_scaling", run_pad_scaling, sections=("pads",)),
    Experiment("pads", run_pads, turns_rear=True, sections=("pads",)),
    Experiment("gripper", run_gripper, sections=("pads",)),
    Experiment("tile_loss", run_tile_loss, sections=("pads",)),
)
