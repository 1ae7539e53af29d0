"""Experiment kind 'limit_surface': synthetic (or measured) patch -> Eq. 1 fit -> 4-toe foot by Minkowski sum."""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np

from .registry import Experiment
from .schema import Config


def run_limit_surface(cfg: Config, out_dirs):
    from gecko_jax.model import limit_surface as L
    from gecko_jax.workflows import plotting

    lc = cfg.experiment.limit_surface
    if lc.csv:
        pts, trial, path_id = L.load_failure_csv(lc.csv)
        groups = path_id
        source = dict(csv=lc.csv)
    else:
        model = L.PatchModel(mu=lc.patch_mu, alpha_deg=lc.patch_alpha_deg, f_max=lc.patch_f_max)
        pts, groups, trial = L.synthetic_experiment(
            model, paths=lc.paths, repeats=lc.repeats, noise=lc.noise, seed=cfg.seed
        )
        # The patch model's parameters, then how it was sampled.
        source = dict(synthetic=dict(dataclasses.asdict(model), paths=lc.paths, repeats=lc.repeats, noise_N=lc.noise))
    fit = L.fit_eq1(pts, groups=groups, bootstrap=lc.bootstrap, seed=cfg.seed)
    toe = L.from_eq1(fit.mu, fit.alpha_deg, fit.f_max)
    angles = list(lc.toe_angles_deg)
    foot = L.minkowski_sum([toe] * len(angles), angles, cap=lc.cap)
    # The foot's own Eq. 1 fit: fit to points sampled on its surface.
    # Sampled like the patch data: rays from the summed toe loading points, out to
    # the summed extent of the patch data (beyond it, compression is unbounded).
    c = len(angles) * np.array([0.0, 0.4 * fit.f_max, 0.1 * fit.f_max])
    reach = len(angles) * float(np.max(np.linalg.norm(pts - pts.mean(0), axis=1)))
    fpts, _ = L.boundary_points(
        lambda f: L.signed_distance(f, foot.A, foot.p), c, L.sphere_directions(1500), s_max=reach
    )
    foot_fit = L.fit_eq1(fpts, bootstrap=0, x0=(fit.mu, fit.alpha_deg, len(angles) * fit.f_max))
    result = dict(
        source=source,
        patch_fit=dict(fit.as_dict(), bootstrap=lc.bootstrap),
        toe=dict(A=np.asarray(toe.A).tolist(), p=np.asarray(toe.p).tolist()),
        toe_angles_deg=angles,
        foot=dict(A=np.asarray(foot.A).tolist(), p=np.asarray(foot.p).tolist()),
        # Fitted without a bootstrap: no standard errors.
        foot_fit={k: v for k, v in foot_fit.as_dict().items() if not k.startswith("se_")},
        compression_cap_N=lc.cap,
    )
    tn_data = pts[np.abs(pts[:, 0]) < lc.slice_halfwidth][:, [1, 2]]
    ft = lc.ln_tangential
    ln_data = pts[np.abs(pts[:, 1] - ft) < lc.slice_halfwidth][:, [0, 2]]
    # Display window: compression up to ~F_max (toe) and its multiple (foot); the
    # surfaces are unbounded above, and the caps only frame the plots.
    disp_cap = 1.2 * fit.f_max
    tn_data = tn_data[tn_data[:, 1] <= disp_cap]
    ln_data = ln_data[ln_data[:, 1] <= disp_cap]
    for d in out_dirs:
        plotting.plot_limit_sections(
            tn_data,
            [
                ("toe: fitted Eq. 1", L.cross_section(toe, "L", 0.0, disp_cap), dict(color="C0")),
                (f"foot: {len(angles)} toes summed", L.cross_section(foot, "L", 0.0, 2 * disp_cap), dict(color="C3")),
            ],
            os.path.join(d, "limit_surface_tn.png"),
            axis="L",
            title=f"tangential-normal section ($F_L$ = 0)\nfit mu={fit.mu:.2f}, alpha*={fit.alpha_deg:.1f}, "
            f"F_max={fit.f_max:.2f} N, mean err {fit.mean_abs_error:.2f} N",
        )
        plotting.plot_limit_sections(
            ln_data,
            [
                (f"toe at F_T = {ft:g} N", L.cross_section(toe, "T", ft, disp_cap), dict(color="C0")),
                (
                    f"foot at F_T = {len(angles) * ft:g} N",
                    L.cross_section(foot, "T", len(angles) * ft, 2 * disp_cap),
                    dict(color="C3"),
                ),
            ],
            os.path.join(d, "limit_surface_ln.png"),
            axis="T",
            title="lateral-normal section: the rotated toes widen the foot laterally",
        )
        plotting.plot_limit_3d(
            pts[pts[:, 2] <= disp_cap],
            L.vertices(toe, cap=disp_cap),
            os.path.join(d, "limit_surface_3d.png"),
            title="failure forces and the fitted toe surface (half, F_L >= 0)",
        )
        with open(os.path.join(d, "limit_surface.json"), "w") as fh:
            json.dump(result, fh, indent=2)
    return dict(
        figure="limit_surface",
        patch_fit=result["patch_fit"],
        foot_fit=result["foot_fit"],
        foot_rows=len(result["foot"]["p"]),
    )


EXPERIMENTS = (Experiment("limit_surface", run_limit_surface, sections=("limit_surface",)),)
