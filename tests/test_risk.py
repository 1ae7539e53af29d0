"""Risk (``gecko_jax.analyses.risk``): random strength, contact loss.

References and tolerances:

* the committed probability: scipy's SLSQP with scipy's exact ``log_ndtr`` on the epigraph
  form, from a start that HiGHS finds (``gecko_jax.solve.reference.slsqp_committed``): 1e-6
  in log P (SLSQP's ftol 1e-14; our bound m mu_final ~ 2e-9); and the closed form
  ``sum_c log Phi(t_c)`` on a statically determinate scene: 1e-8;
* the chance-constrained margin: HiGHS (``gecko_jax.solve.reference.lp_scene_margin``) on the
  scene with its rows shifted by ``sigma Phi^-1(1 - eps)``, the quantile from scipy
  (``scipy.stats.norm.ppf``, not jax's ``ndtri``): 1e-6 N (the exact LP's certified tolerance is
  1e-7 N plus rounding; HiGHS' own is 1e-9);
* contact loss: HiGHS on every sub-scene built by hand (each subset of contacts removed):
  1e-6 N; a subset that cannot balance gravity is checked infeasible by scipy's ``linprog``
  on its equilibrium alone;
* the Monte Carlo probability: a closed form, ``prod_c Phi(min_j (a_j . f_c - pbar_j) /
  sigma_j)``, on a statically determinate scene (the forces are fixed by equilibrium, so each
  contact holds or fails on its own draw): inside the 99.9% Wilson interval of 20,000 samples
  (the seed is fixed, so the test is deterministic; the interval is the estimator's own
  error, about 0.011 wide); and sample by sample against HiGHS on the same draws (every
  certified decision agrees: the margins differ by < 1e-6 N, so only a sample within 1e-6 N of
  the floor could differ, and the test asserts there is none);
* Wilson's interval: ``scipy.stats.binomtest(...).proportion_ci(method="wilson")``, 1e-12;
* gradients: central finite differences, step 1e-4 in a sigma scale: the smoothed margin is
  smooth, error ``O(h^2)`` ~ 1e-8 plus the barrier point's centring error: 1e-4 relative.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
import scipy.stats

import gecko_jax as gj
from gecko_jax.analyses import committed, risk
from gecko_jax.analyses.selection import TIE_N
from gecko_jax.model import scene as sc
from gecko_jax.model import statics
from gecko_jax.model.scene import Contact, Scene
from gecko_jax.solve import reference

ADH = gj.DirectionalAdhesion(1.0, 25.0, 3.0)


def stickybot(incline):
    return sc.from_robot(gj.stickybot(), ADH, incline, gj.stickybot_angles(10.0, 180.0), lateral_internal=False)


def cap_std(scene, sd):
    """F_max ~ N(3 N, sd): sigma on each foot's cap row (Eq. 1's last row), none on the tail."""
    return [np.where(np.arange(c.n_rows) == c.n_rows - 1, sd if c.name != "tail" else 0.0, 0.0) for c in scene.contacts]


def shifted(scene, p_std, z):
    return scene.replace(
        contacts=tuple(c.replace(p=np.asarray(c.p) + s * z) for c, s in zip(scene.contacts, p_std, strict=True))
    )


@pytest.mark.parametrize("incline", [90.0, 135.0])
@pytest.mark.parametrize("eps", [0.01, 0.05])
def test_chance_margin_against_highs_on_shifted_rows(incline, eps):
    s = stickybot(incline)
    p_std = cap_std(s, 0.6)
    sol = risk.chance_margin(s, p_std, eps, settings=gj.BarrierSettings.exact())
    ref = reference.lp_scene_margin(shifted(s, p_std, scipy.stats.norm.ppf(1 - eps)))
    assert bool(sol.converged)
    np.testing.assert_allclose(float(sol.margin), float(ref), atol=1e-6)
    # The certified bracket holds HiGHS' optimum, to HiGHS' own tolerance (1e-9).
    assert float(sol.lower) <= ref + 1e-9 and ref <= float(sol.upper) + 1e-9
    # A stricter eps shifts the rows further: the margin falls.
    looser = risk.chance_margin(s, p_std, 0.25, settings=gj.BarrierSettings.exact())
    assert float(looser.margin) > float(sol.margin)


def _infeasible_equilibrium(scene):
    W, b = (np.asarray(x) for x in statics.scene_equilibrium(jax.tree_util.tree_map(np.asarray, scene)))
    res = scipy.optimize.linprog(np.zeros(W.shape[1]), A_eq=W, b_eq=b, bounds=(None, None), method="highs")
    return res.status == 2


@pytest.mark.parametrize("k", [1, pytest.param(2, marks=pytest.mark.full)])
def test_contingency_against_brute_force_highs(k):
    s = stickybot(110.0)
    out = risk.contingency(s, k)
    assert len(out.removed) == len(out.names) == out.margin.shape[0]
    for j, removed in enumerate(out.removed):
        sub = s.replace(contacts=tuple(c for i, c in enumerate(s.contacts) if i not in removed))
        if np.isneginf(out.margin[j]):
            assert _infeasible_equilibrium(sub), removed
            assert np.isneginf(out.upper[j])
            continue
        assert out.converged[j]
        np.testing.assert_allclose(out.margin[j], reference.lp_scene_margin(sub), atol=1e-6)
    # The worst is the first subset within TIE_N (1e-9 N) of the smallest margin: ties between
    # mirror-image subsets are decided by order, not rounding.
    assert np.min(out.margin) <= out.worst_margin <= np.min(out.margin) + TIE_N
    assert out.margin[out.worst] == out.worst_margin
    assert np.all(out.margin[: out.worst] > out.worst_margin + TIE_N)


@pytest.mark.full
def test_contingency_batched_matches_one_by_one():
    s = sc.from_robot(
        gj.stickybot(), ADH, np.array([60.0, 120.0]), gj.stickybot_angles(10.0, 180.0), lateral_internal=False
    )
    out = risk.contingency(s, 1)
    assert out.margin.shape == (5, 2) and out.worst.shape == (2,)
    for b in range(2):
        one = risk.contingency(sc.take(sc.broadcast_flat(s, (2,), np.float64), b), 1)
        np.testing.assert_allclose(out.margin[:, b], one.margin, atol=1e-9)


def determinate_scene(rng):
    """Three contacts with two force unknowns each: six unknowns, six equilibrium rows, so
    equilibrium alone fixes every force; each contact has two limit rows."""
    while True:
        pos = rng.uniform(-0.2, 0.2, (3, 3))
        bases = [np.eye(3)[:, [0, 2]], np.eye(3)[:, [1, 2]], np.eye(3)[:, [0, 1]]]
        contacts = []
        for i in range(3):
            A = rng.normal(size=(2, 3))
            A /= np.linalg.norm(A, axis=1, keepdims=True)
            contacts.append(Contact(pos[i], np.eye(3), A, np.zeros(2), bases[i], (True, True), name=f"c{i}"))
        scene = Scene(tuple(contacts), np.array([0.0, 0.0, -1.0]), 0.5)
        W, b = (np.asarray(x) for x in statics.scene_equilibrium(scene))
        if np.linalg.cond(W) < 50:
            break
    x = np.linalg.solve(W, b)
    forces = [bases[i] @ x[2 * i : 2 * i + 2] for i in range(3)]
    # Place pbar so each row's nominal slack is between 0.5 and 1.5 sigma of its own.
    sig = [rng.uniform(0.5, 2.0, 2) for _ in range(3)]
    pbar = [contacts[i].A @ forces[i] - rng.uniform(0.3, 1.5, 2) * sig[i] for i in range(3)]
    scene = scene.replace(contacts=tuple(c.replace(p=p) for c, p in zip(contacts, pbar, strict=True)))
    t = [np.min((contacts[i].A @ forces[i] - pbar[i]) / sig[i]) for i in range(3)]
    return scene, sig, float(np.prod(scipy.stats.norm.cdf(t)))


@pytest.mark.full
def test_hold_probability_against_closed_form_and_highs():
    scene, sig, closed = determinate_scene(np.random.default_rng(3))
    hp = risk.hold_probability(scene, sig, samples=20_000, seed=11, confidence=0.999)
    assert hp.undecided == 0
    assert hp.ci_low <= closed <= hp.ci_high, (closed, hp.ci_low, hp.ci_high)
    # Sample by sample against HiGHS on the same draws.
    xi = np.random.default_rng(11).standard_normal((20_000, 3))[:300]
    ours = gj.solve_scene(risk.strength_scene(scene, sig, xi), settings=gj.BarrierSettings.exact())
    ref = reference.lp_scene_margin(risk.strength_scene(scene, sig, xi))
    assert np.min(np.abs(ref)) > 1e-6
    np.testing.assert_array_equal(np.asarray(ours.lower) >= 0.0, ref >= 0.0)


def test_wilson_interval_against_scipy():
    for k, n in [(0, 100), (37, 100), (99_000, 100_000), (100, 100)]:
        lo, hi = risk.wilson_interval(k, n, 0.95)
        ci = scipy.stats.binomtest(k, n).proportion_ci(0.95, method="wilson")
        np.testing.assert_allclose([lo, hi], [ci.low, ci.high], atol=1e-12)


@pytest.mark.full
def test_chance_margin_and_smoothed_probability_gradients_against_finite_differences():
    s = stickybot(120.0)
    base = cap_std(s, 1.0)

    def chance(scale):
        return risk.chance_margin(s, [scale * b for b in base], 0.05).margin

    g = float(jax.grad(chance)(0.5))
    h = 1e-4
    fd = (float(chance(0.5 + h)) - float(chance(0.5 - h))) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-4)
    assert g < 0  # a wider spread at the same eps lowers the margin

    xi = jnp.asarray(np.random.default_rng(0).standard_normal((200, s.n_contacts)))

    def smooth(scale):
        return risk.smoothed_hold_probability(s, [scale * b for b in base], xi, floor=0.0, tau=0.05)

    g = float(jax.grad(smooth)(0.5))
    fd = (float(smooth(0.5 + h)) - float(smooth(0.5 - h))) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-6)


def test_bad_input_is_named_before_any_solve():
    s = stickybot(90.0)
    good = cap_std(s, 0.3)
    bad_neg = [b.copy() for b in good]
    bad_neg[1][3] = -0.1
    with pytest.raises(ValueError, match=r"p_std\[1\].*>= 0"):
        risk.chance_margin(s, bad_neg, 0.05)
    bad_nan = [b.copy() for b in good]
    bad_nan[0][0] = np.nan
    with pytest.raises(ValueError, match=r"p_std\[0\].*finite"):
        risk.hold_probability(s, bad_nan)
    with pytest.raises(ValueError, match="one entry per contact"):
        risk.chance_margin(s, good[:3], 0.05)
    with pytest.raises(ValueError, match="one sigma per row"):
        risk.chance_margin(s, [np.zeros(2)] * 5, 0.05)
    for eps in (0.0, 0.5, -0.1, 0.7):
        with pytest.raises(ValueError, match=r"eps must lie in \(0, 0.5\)"):
            risk.chance_margin(s, good, eps)
    with pytest.raises(ValueError, match="samples must be an integer >= 100"):
        risk.hold_probability(s, good, samples=99)
    for k in (0, 5, 7):
        with pytest.raises(ValueError, match=r"k must be an integer in \[1, 4\]"):
            risk.contingency(s, k)


@pytest.mark.parametrize("incline", [90.0, 120.0, 135.0])
def test_committed_probability_against_slsqp_and_below_adaptive(incline):
    s = stickybot(incline)
    p_std = cap_std(s, 0.6)
    cp = committed.committed_probability(s, p_std)
    assert bool(cp.converged)
    ref = reference.slsqp_committed(s, p_std)
    # SLSQP's ftol 1e-14 on an objective of order 1, our bound m mu_final = 1.7e-9: 1e-6.
    np.testing.assert_allclose(float(cp.log_p), ref, atol=1e-6)
    assert float(cp.log_p) <= float(cp.log_p_upper)
    # Adaptive >= committed: the committed forces are one choice the adaptive robot may make.
    hp = risk.hold_probability(s, p_std, samples=2_000, seed=1, confidence=0.999)
    assert hp.ci_high >= float(cp.p)


@pytest.mark.full
def test_committed_probability_closed_form_on_a_determinate_scene():
    # Equilibrium fixes the forces: the committed probability is the product of Phi's.
    scene, sig, closed = determinate_scene(np.random.default_rng(3))
    cp = committed.committed_probability(scene, sig)
    assert bool(cp.converged)
    np.testing.assert_allclose(float(cp.log_p), np.log(closed), atol=1e-8)


@pytest.mark.full
def test_committed_probability_gradient_against_finite_differences():
    s = stickybot(110.0)
    base = cap_std(s, 0.6)

    def f(scale):
        return committed.committed_probability(s, [scale * b for b in base]).log_p

    g = float(jax.grad(f)(1.0))
    h = 1e-4
    fd = (float(f(1.0 + h)) - float(f(1.0 - h))) / (2 * h)
    # The optimum is accurate to m mu_final ~ 1e-9 in log P: FD error ~1e-9 / 1e-4 plus O(h^2).
    np.testing.assert_allclose(g, fd, rtol=1e-4)
    # The mass: a heavier robot is less likely to hold.
    gm = float(jax.grad(lambda mass: committed.committed_probability(s.replace(mass=mass), base).log_p)(0.37))
    fdm = (
        float(committed.committed_probability(s.replace(mass=0.37 + h), base).log_p)
        - float(committed.committed_probability(s.replace(mass=0.37 - h), base).log_p)
    ) / (2 * h)
    np.testing.assert_allclose(gm, fdm, rtol=1e-4)
    assert gm < 0


@pytest.mark.full
def test_committed_probability_flags_infeasible_deterministic_rows():
    # Equilibrium fixes the forces; a deterministic row (sigma 0) that they violate leaves no
    # committed forces at all: log P = -inf, flagged, never a number.
    scene, sig, _ = determinate_scene(np.random.default_rng(3))
    c = scene.contacts[0]
    W, b = (np.asarray(x) for x in statics.scene_equilibrium(scene))
    f0 = np.asarray(c.basis) @ np.linalg.solve(W, b)[:2]
    p = np.asarray(c.p).copy()
    p[0] = np.asarray(c.A)[0] @ f0 + 0.5  # row 0 now needs 0.5 N more than it can get
    scene = scene.replace(contacts=(c.replace(p=p),) + scene.contacts[1:])
    sig = [np.array([0.0, sig[0][1]])] + list(sig[1:])
    cp = committed.committed_probability(scene, sig)
    assert not bool(cp.converged)
    assert np.isneginf(float(cp.log_p)) and float(cp.p) == 0.0


def test_strength_std_puts_the_spread_on_each_models_strength_row():
    # The rows of Eq. 1 and of a microspine toe (their docstrings): the strength row is
    # F_max - F_T >= 0, Eq. 1's fourth and the toe's fifth; a tail and a friction cone have none.
    spine = gj.Microspine(f_max=4.0)
    s = sc.from_robot(gj.stickybot(), [ADH, ADH, spine, spine], 90.0, np.zeros(4))
    out = risk.strength_std(s, 0.6)
    for c, sig in zip(s.contacts, out, strict=True):
        A, p = np.asarray(c.A), np.asarray(c.p)
        if c.name == "tail":
            assert not np.any(sig)
            continue
        (j,) = np.flatnonzero(sig)
        np.testing.assert_array_equal(A[j], [0.0, -1.0, 0.0])
        assert p[j] == -(3.0 if c.model == "directional_adhesion" else 4.0) and sig[j] == 0.6
    assert [int(np.flatnonzero(x)[0]) for x in out[:4]] == [3, 3, 4, 4]
    per = risk.strength_std(s, np.array([0.1, 0.2, 0.3, 0.4, 9.0]))  # the tail's value is ignored
    assert [float(np.max(x)) for x in per] == [0.1, 0.2, 0.3, 0.4, 0.0]
    for bad, match in (
        (-0.1, "sd must be finite and >= 0"),
        (np.nan, "sd must be finite"),
        (np.ones(3), "one value per contact"),
    ):
        with pytest.raises(ValueError, match=match):
            risk.strength_std(s, bad)


def _step_lp_without(robot, step, i, removed):
    """HiGHS on the step's own LP (``reference.lp_step_margin``, which writes the body's inertia into
    its equilibrium by hand) at sample ``i`` with contacts ``removed``: a preloading foot as a stance
    foot, a releasing one gone (step_contingency's model)."""
    from gecko_jax.analyses import gait

    mode = np.asarray(step.mode).copy()
    mode[mode == gait.PRELOAD] = gait.STANCE
    mode[mode == gait.RELEASE] = gait.SWING
    for name in removed:
        if name == "tail":
            robot = robot.replace(tail_position=None)
        else:
            mode[i, int(name[4:]) - 1] = gait.SWING
    return reference.lp_step_margin(robot, ADH, step.replace(mode=mode), i)[0]


def test_step_contingency_against_highs_on_the_steps_own_lp():
    from gecko_jax.analyses import gait

    rb = gj.stickybot()
    # The climbing step with inertia (a 2 Hz stride: a large d'Alembert load) on the wall.
    step = gait.trot_step(rb, incline_deg=90.0, stride_hz=2.0, samples_per_phase=2)
    res = risk.step_contingency(rb, ADH, step, k=1)
    assert len(res) == step.n_samples
    four, two = 0, 0
    for i, out in enumerate(res):
        holding = np.isin(np.asarray(step.mode)[i], (gait.STANCE, gait.PRELOAD))
        assert out is not None and len(out.names) == holding.sum() + 1
        for j, names in enumerate(out.names):
            ref = _step_lp_without(rb, step, i, names)
            if np.isneginf(out.margin[j]):
                assert np.isnan(ref), (i, names)  # HiGHS finds the LP infeasible too
                continue
            assert out.converged[j]
            # The exact LP's certified 1e-7 N and HiGHS' 1e-9 on a margin of order 1 N: 1e-6 N.
            np.testing.assert_allclose(out.margin[j], ref, atol=1e-6, err_msg=str((i, names)))
        four += holding.sum() == 4
        two += holding.sum() == 2
    assert four and two  # both kinds of phase were checked


@pytest.mark.full
def test_risk_experiments_write_documented_files(tmp_path):
    """'risk' and 'contingency' end to end (small), their files re-checked from the files alone: the
    chance margins and critical strength by HiGHS on the written scenes, the committed log P and the
    safety factor by SLSQP, the subsets' margins by HiGHS."""
    import json

    from helpers import compose_config

    from gecko_sweeps.run import run_experiment

    small = ["solver.progress=false", f"out_dir={tmp_path}"]
    cfg = compose_config(
        [
            "experiment=risk",
            "experiment.risk.inclines_deg=[90,135]",
            "experiment.risk.spreads=[0.0,0.2]",
            "experiment.risk.eps=[0.05]",
            "experiment.risk.samples=500",
            "experiment.risk.highs_checks=2",
            "experiment.risk.highs_samples=30",
            *small,
        ]
    )
    s = run_experiment(cfg, str(tmp_path / "risk"))
    assert s["max_chance_minus_highs_N"] <= 1e-6 and s["monte_carlo_decisions_unlike_highs"] == 0
    assert s["committed_flagged"] == 0 and s["adaptive_at_least_committed"]
    data = json.loads((tmp_path / "risk.json").read_text())
    assert [c["name"] for c in data["cases"]][-1] == "reachbot" and len(data["cases"]) == 5
    rb = data["cases"][-1]
    t_up = 10.4 * 3.71 * np.sqrt(3) / 4  # the closed form of test_reachbot_committed_tensions_...
    np.testing.assert_allclose(sorted(rb["tensions_committed_N"])[4:], t_up, atol=1e-6)
    assert rb["scene"]["gravity_magnitude"] == 3.71 and rb["cvxpy"]["log_p_log_normcdf"] < rb["log_p_committed"]
    one = sc.scene_from_dict(rb["scene"])
    p_std = [np.asarray(c["p_std"]) for c in rb["scene"]["contacts"]]
    np.testing.assert_allclose(rb["log_p_committed"], reference.slsqp_committed(one, p_std), atol=1e-6)
    assert rb["ci"][0] <= rb["p_adaptive"] <= rb["ci"][1] and rb["ci"][1] >= rb["p_committed"]
    for case in data["cases"][:-1]:
        one = sc.scene_from_dict(case["scene"])
        p_std = [np.asarray(c["p_std"]) for c in case["scene"]["contacts"]]
        for ch in case["chance"]:
            ref = reference.lp_scene_margin(shifted(one, p_std, scipy.stats.norm.ppf(1 - ch["eps"])))
            np.testing.assert_allclose(ch["margin"], ref, atol=1e-6)
        assert case["ci"][0] <= case["p_adaptive"] <= case["ci"][1] and case["samples"] == 500
        assert np.asarray(case["forces_committed"]).shape == (one.n_contacts, 3)
        if case["spread"] > 0:
            np.testing.assert_allclose(case["log_p_committed"], reference.slsqp_committed(one, p_std), atol=1e-6)
    curves = data["curves"]
    for inc, v in curves["inclines"].items():
        nominal = sc.scene_from_dict(
            data["cases"][[c.get("incline_deg") for c in data["cases"]].index(float(inc))]["scene"]
        )
        mask = [np.asarray(c.A)[:, 1] == -1 for c in nominal.contacts]
        mask = [m & (c.name != "tail") for m, c in zip(mask, nominal.contacts, strict=True)]

        def at(F, scene=nominal, mask=mask):
            return scene.replace(
                contacts=tuple(
                    c.replace(p=np.where(m, -F, np.asarray(c.p))) for c, m in zip(scene.contacts, mask, strict=True)
                )
            )

        # The critical strength: HiGHS' margin crosses the floor (0) there (bisection to 1e-12 N).
        F = v["critical_f_max_N"]
        assert reference.lp_scene_margin(at(F * (1 + 1e-6))) >= -1e-9 > reference.lp_scene_margin(at(F * (1 - 1e-6)))
        # The safety factor: SLSQP's committed probability at F_max ~ N(SF F, 0.2 SF F) is 1 - eps.
        sf = v["safety_factor"]["0.05"][1]
        mean = sf * F
        scaled = at(mean)
        ref = reference.slsqp_committed(scaled, risk.strength_std(scaled, np.r_[[0.2 * mean] * 4, 0.0]))
        np.testing.assert_allclose(ref, np.log(0.95), atol=1e-6)

    cfg = compose_config(
        [
            "experiment=contingency",
            "experiment.contingency.inclines.step=45",
            "experiment.contingency.other_robots=[]",
            "experiment.contingency.highs_checks=2",
            "experiment.gait.samples_per_phase=2",
            *small,
        ]
    )
    s = run_experiment(cfg, str(tmp_path / "contingency"))
    assert s["max_highs_difference_N"] <= 1e-6 and s["highs_checked_subsets"] > 0
    data = json.loads((tmp_path / "contingency.json").read_text())
    assert {c["k"] for c in data["cases"]} == {1, 2}
    for case in data["cases"][::2]:
        one = sc.scene_from_dict(case["scene"])
        names = [c.name for c in one.contacts]
        for sub in case["subsets"]:
            rest = one.replace(contacts=tuple(c for c in one.contacts if c.name not in sub["removed"]))
            assert set(sub["removed"]) <= set(names)
            if not sub["balances"]:
                assert _infeasible_equilibrium(rest)
            else:
                np.testing.assert_allclose(sub["margin"], reference.lp_scene_margin(rest), atol=1e-6)
        key = [-np.inf if not x["balances"] else x["margin"] for x in case["subsets"]]
        first = next(i for i, v in enumerate(key) if v <= min(key) + TIE_N)  # ties go to the first
        assert case["worst"]["removed"] == case["subsets"][first]["removed"]
    st = data["step"]
    assert len(st["t"]) == len(st["worst"]) == len(st["removed_margin"]["foot1"])

    cfg = compose_config(
        [
            "experiment=design_risk",
            "experiment.design_risk.margin_steps=4",
            "experiment.design_risk.steps=3",
            "experiment.design_risk.samples=500",
            *small,
        ]
    )
    s = run_experiment(cfg, str(tmp_path / "design_risk"))
    data = json.loads((tmp_path / "design_risk.json").read_text())
    assert [d["name"] for d in data["designs"]] == ["stickybot", "max_margin", "max_p_hold"]
    # The P(hold) design starts from the max-margin one and keeps its best iterate.
    assert np.sum(data["designs"][2]["log_p_committed"]) >= np.sum(data["designs"][1]["log_p_committed"]) - 1e-12
    for d in data["designs"]:
        # The design rebuilt from the file's own numbers, and the scenes the file writes for it.
        rb = gj.Robot(np.asarray(d["foot_positions"]), data["mass_kg"], np.asarray(d["tail_position"]))
        limit = gj.DirectionalAdhesion(data["mu"], d["alpha_deg"], data["f_max_N"])
        for task, inc in enumerate(data["inclines_deg"]):
            ang = np.asarray(d["foot_angles_deg"])[task]
            one = sc.from_robot(rb, limit, inc, ang, lateral_internal=data["lateral_internal"])
            one = jax.tree_util.tree_map(np.asarray, one)
            written = sc.scene_from_dict(d["scenes"][task])
            for a, b in zip(one.contacts, written.contacts, strict=True):
                np.testing.assert_allclose(np.asarray(b.A), np.asarray(a.A), atol=1e-12)
                np.testing.assert_allclose(np.asarray(b.p), np.asarray(a.p), atol=1e-12)
                np.testing.assert_allclose(np.asarray(b.position), np.asarray(a.position), atol=1e-12)
            ref = reference.slsqp_committed(one, risk.strength_std(one, data["spread"] * data["f_max_N"]))
            np.testing.assert_allclose(d["log_p_committed"][task], ref, atol=1e-6)
            np.testing.assert_allclose(d["margin_lp"][task], reference.lp_scene_margin(one), atol=1e-6)
            assert d["ci"][task][0] <= d["p_adaptive"][task] <= d["ci"][task][1]
            assert d["ci"][task][1] >= d["p_committed"][task]  # adaptive >= committed
    assert (tmp_path / "risk.png").stat().st_size > 10_000 and (tmp_path / "contingency.png").stat().st_size > 10_000


@pytest.mark.full
def test_reachbot_committed_tensions_against_closed_form_slsqp_and_cvxpy():
    """ReachBot's tension-planner case (gecko_jax.model.cables.reachbot_scene): every cable is radial, so
    by symmetry the four upper cables share the weight, t = m G sqrt(3) / 4, and the lower four go
    slack: log P = 4 log Phi((30 - t) / 6) + 4 log Phi(5) (scipy's log_ndtr), 1e-8 (the bound m mu_final
    ~ 2.4e-9). SLSQP with the exact log Phi: 1e-6 in log P. cvxpy's log_normcdf (ReachBot's own
    formulation, Clarabel) finds the same tensions (1e-5 N) but reports a log P ~3e-3 lower: its
    approximation of log Phi, not its optimizer (the exact value at its tensions is ours to 1e-7)."""
    import scipy.special

    from gecko_jax.model import cables

    s = cables.reachbot_scene()
    p_std = [np.array([0.0, 0.0, 6.0])] * 8
    cp = committed.committed_probability(s, p_std)
    assert bool(cp.converged)
    t_up = 10.4 * 3.71 * np.sqrt(3) / 4
    closed = 4 * scipy.special.log_ndtr((30 - t_up) / 6) + 4 * scipy.special.log_ndtr(5.0)
    np.testing.assert_allclose(float(cp.log_p), closed, atol=1e-8)
    assert float(cp.log_p) <= closed + 1e-12 <= float(cp.log_p_upper) + 1e-12
    upper = np.array([np.asarray(c.position)[2] > 0 for c in s.contacts])
    t = np.asarray(cp.forces)[:, 2]
    np.testing.assert_allclose(t[upper], t_up, atol=1e-6)
    np.testing.assert_allclose(t[~upper], 0.0, atol=1e-6)
    np.testing.assert_allclose(float(cp.log_p), reference.slsqp_committed(s, p_std), atol=1e-6)

    value, t_cvx = reference.cvxpy_committed(s, p_std)  # one unknown per cable: its tension
    np.testing.assert_allclose(t_cvx, t, atol=1e-5)
    exact_at_cvx = float(np.sum(scipy.special.log_ndtr((30 - t_cvx) / 6)))
    np.testing.assert_allclose(exact_at_cvx, closed, atol=1e-7)
    assert 1e-3 < closed - value < 5e-3  # the approximation's error, as measured


@pytest.mark.full
def test_committed_probability_against_slsqp_on_random_scenes():
    """Random four-footed robots with tails (tests/helpers.random_robot), random Eq. 1 surfaces, inclines
    and foot angles, each foot's F_max spread 10-50%: one batched call against SLSQP with the exact log
    Phi stance by stance (1e-6 in log P, as above). A stance whose deterministic rows cannot all hold
    gets -inf, flagged: HiGHS finds no margin > 0 for those rows alone (the random rows set far aside)."""
    from helpers import random_adhesion, random_robot

    rng = np.random.default_rng(11)
    scenes, stds = [], []
    for _ in range(10):
        s = sc.from_robot(
            random_robot(rng, n_feet=4, tail=True),
            random_adhesion(rng),
            float(rng.uniform(0.0, 150.0)),
            rng.uniform(-180.0, 180.0, 4),
            lateral_internal=False,
        )
        s = jax.tree_util.tree_map(np.asarray, s)
        scenes.append(s)
        f_max = -float(np.asarray(s.contacts[0].p)[3])
        stds.append(risk.strength_std(s, rng.uniform(0.1, 0.5, 5) * f_max))
    batch = sc.stack_scenes(scenes)
    p_std = [np.stack([x[i] for x in stds]) for i in range(5)]
    cp = committed.committed_probability(batch, p_std)
    feasible = 0
    for i, (s, sig) in enumerate(zip(scenes, stds, strict=True)):
        if np.isneginf(float(cp.log_p[i])):
            assert not bool(cp.converged[i])
            far = shifted(s, [np.where(x > 0, 1.0, 0.0) for x in sig], -1e3)
            assert reference.lp_scene_margin(far) <= 1e-9
            continue
        assert bool(cp.converged[i])
        np.testing.assert_allclose(float(cp.log_p[i]), reference.slsqp_committed(s, sig), atol=1e-6)
        feasible += 1
    assert feasible >= 5  # most random stances hold: the comparison is not vacuous
