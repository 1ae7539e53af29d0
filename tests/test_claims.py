"""Experiments 'tail_study' and 'preload' end to end (coarse grids): documented files and columns,
the summary's claims re-derived from the data, and bad overrides named.

References: each runner checks itself against HiGHS (its summary's max |HiGHS - ours|); here the
data files are re-checked against ``gecko_jax.solve.reference`` at a few rows, and the claims against the
columns they summarize. Tolerances: exact-mode brackets (1e-7 N); the step's smoothed margins lie
within their gap bound (m / t_final) of the exact LP.
"""

import csv

import numpy as np
import pytest
from helpers import compose_config

import gecko_jax as gj
from gecko_jax.analyses import demand
from gecko_jax.model import scene
from gecko_jax.solve import reference
from gecko_sweeps.claims_run import PRELOAD_COLUMNS, TAIL_STUDY_COLUMNS
from gecko_sweeps.run import run_experiment


def _read(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    head, body = rows[0], rows[1:]
    return head, {k: np.array([float(r[i]) if r[i] != "" else np.nan for r in body]) for i, k in enumerate(head)}


@pytest.mark.full
def test_tail_study_outputs_and_claims(tmp_path):
    cfg = compose_config(
        ["experiment=tail_study", "solver.progress=false", "experiment.tail_study.inclines_deg.step=15"]
    )
    s = run_experiment(cfg, str(tmp_path))
    head, c = _read(tmp_path / "tail_study.csv")
    assert head == TAIL_STUDY_COLUMNS
    assert (tmp_path / "tail_study.png").stat().st_size > 10_000
    assert s["max_abs_highs_minus_ours_N"] <= 1e-7 and s["highs_checked"] >= 40
    assert s["flagged_not_certified_infeasible"] == 0
    inc = c["incline_deg"]
    i90 = int(np.argmin(np.abs(inc - 90)))
    # The paper's claim in its own terms: on the wall the tail lowers the front limbs' adhesion.
    assert c["front_adhesion_tail"][i90] < c["front_adhesion_no_tail"][i90]
    assert s["front_adhesion_at_90_N"]["tail"] == pytest.approx(c["front_adhesion_tail"][i90])
    # Empty exactly where no forces satisfy the limits (the support margin < 0 there).
    empty = np.isnan(c["front_adhesion_tail"])
    assert np.all(c["margin_tail_support"][empty] < 1e-7)
    # Re-check two rows against HiGHS here.
    rb = gj.stickybot(tail_formulation="support")
    for i in (0, i90):
        ang = np.zeros(4)
        ref = reference.lp_solve(rb, gj.DirectionalAdhesion(1.0, 25.0, 3.0), inc[i], ang, lateral_internal=False)
        assert abs(ref.margin - c["margin_tail_support"][i]) <= 1e-7
        sc = demand.demand_scene(
            scene.from_robot(rb, gj.DirectionalAdhesion(1.0, 25.0, 3.0), inc[i], ang, lateral_internal=False), (0, 1)
        )
        assert abs(-reference.lp_scene(sc).margin - c["front_adhesion_tail"][i]) <= 1e-7


@pytest.mark.full
def test_preload_outputs_and_optimum(tmp_path):
    cfg = compose_config(
        [
            "experiment=preload",
            "experiment.preload.preloads.step=0.25",
            "experiment.preload.dynamic=false",
            "experiment.preload.bisection_steps=12",
            "experiment.preload.reference_checks=2",
            "experiment.gait.samples_per_phase=3",
        ]
    )
    s = run_experiment(cfg, str(tmp_path))
    head, c = _read(tmp_path / "preload.csv")
    assert head == [k for k in PRELOAD_COLUMNS if k != "min_margin_stride_dynamic"]
    assert (tmp_path / "preload.png").stat().st_size > 10_000
    np.testing.assert_allclose(c["alpha_deg"], gj.PreloadAdhesion().alpha_deg(c["preload_N"]), rtol=1e-6)
    best = s["best"]["quasi_static"]
    # The bisection's optimum is no worse than the grid's best, and interior: preload trades off.
    assert best["min_margin_N"] >= np.nanmax(c["min_margin_stride"]) - 1e-6
    assert c["preload_N"][0] < best["preload_N"] < c["preload_N"][-1]
    assert best["grad_left"] > 0 > best["grad_right"]
    assert s["max_abs_highs_minus_ours_N"] <= s["gap_bound_N"] + 1e-9


@pytest.mark.parametrize(
    "override, match",
    [
        ("experiment=preload experiment.preload.alpha_light_deg=40", r"experiment\.preload\.alpha_light_deg"),
        ("experiment=preload experiment.preload.preloads.start=0", r"experiment\.preload\.preloads\.start must be > 0"),
        ("experiment=tail_study experiment.tail_study.inclines_deg.stop=200", r"experiment\.tail_study\.inclines_deg"),
        ("experiment=tail_study robot=tripod", r"tail_study needs a robot with a tail"),
        ("robot.tail_formulation=push", r"robot\.tail_formulation must be 'row'"),
    ],
)
def test_bad_claims_overrides_are_named(override, match):
    with pytest.raises(Exception, match=match):
        compose_config(override.split())
