"""A climbing step (gecko_jax.analyses.gait): the trot's A-B-C-D conditions, both strategies against
independent references (HiGHS for the margin, scipy trust-constr for the least effort), the
inertial equilibrium checked in numpy, gradients against finite differences, clear errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import random_robot, random_step

import gecko_jax as gj
from gecko_jax.analyses import gait
from gecko_jax.solve import reference as ref

ADH15 = gj.DirectionalAdhesion(1.0, 15.0, 3.0)
ROBOT = gj.stickybot()
G = 9.81


# The tests that share the stride's solves run on one xdist worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("gait_trot")


@pytest.fixture(scope="module")
def trot():
    # StickyBot's stride at 1 Hz (12 cm/s): inertial loads of ~0.7 m/s^2, fore-aft actuation.
    step = gait.trot_step(ROBOT, stride_hz=1.0, samples_per_phase=4)
    mm = gait.max_margin(ROBOT, ADH15, step, lateral_internal=False)
    le = gait.least_effort(ROBOT, ADH15, step, 0.08, lateral_internal=False)
    return step, jax.tree_util.tree_map(np.asarray, mm), jax.tree_util.tree_map(np.asarray, le)


def _rot(phi_deg):
    c, s = np.cos(np.deg2rad(phi_deg)), np.sin(np.deg2rad(phi_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _equilibrium_residual(robot, step, i, forces_body, tail_force):
    # Newton with the body's acceleration, written here from docs/model.md: sum f = m a - F_g, sum r x f = 0.
    th = np.deg2rad(step.incline_deg[i])
    m = float(robot.mass)
    f_sum = forces_body.sum(0) + np.array([0.0, 0.0, tail_force])
    grav = m * G * np.array([0.0, -np.sin(th), -np.cos(th)])
    moment = np.cross(step.foot_positions[i], forces_body).sum(0)
    if robot.tail_position is not None:
        moment += np.cross(robot.tail_position, [0.0, 0.0, tail_force])
    return max(np.max(np.abs(f_sum - (m * step.com_accel[i] - grav))), np.max(np.abs(moment)))


def _held_margin(adh, step, i, forces_body, tail_force, has_tail):
    # Smallest normalized distance of each holding foot's force (foot frame) to its rows.
    A, p = (np.asarray(v) for v in adh.rows())
    d = [np.inf]
    for j in range(step.n_feet):
        if step.mode[i, j] in (gait.STANCE, gait.PRELOAD):
            ff = _rot(step.foot_angles_deg[i, j]).T @ forces_body[j]
            d.append(np.min((A @ ff - p) / np.linalg.norm(A, axis=1)))
    if has_tail:
        d.append(tail_force)
    return min(d)


def test_trot_keyframes_follow_fig11():
    step = gait.trot_step(ROBOT)
    lab = {name: i for i, name in enumerate(step.labels) if name}
    assert set(lab) == {"A", "B", "C", "D"}
    fl, fr = 1, 0  # foot 2 (front left) and foot 1 (front right), 0-based
    assert step.mode[lab["A"], fl] == gait.PRELOAD and step.preload[lab["A"], fl] == 0.3
    assert step.mode[lab["B"], fl] == gait.STANCE and step.mode[lab["B"], fr] == gait.SWING
    assert step.mode[lab["C"], fr] == gait.PRELOAD
    assert step.mode[lab["D"], fl] == gait.RELEASE and step.release[lab["D"], fl] == 0.0
    assert step.t[lab["D"]] == pytest.approx(0.6 * 2.0)  # duty factor 0.6 of a 2 s stride
    # A stance foot is fixed on the wall: in the body frame it moves down by the body's travel.
    stance = step.mode[:, fl] == gait.STANCE
    y_c, _, _ = gait.com_motion(step.t, 0.5, 0.12)
    np.testing.assert_allclose(np.ptp(step.foot_positions[stance, fl, 1] + y_c[stance]), 0.0, atol=1e-12)
    # Diagonal partners move together; the other pair is half a stride out of phase.
    np.testing.assert_array_equal(step.mode[:, 1], step.mode[:, 3])
    np.testing.assert_array_equal(step.mode[:, 0], step.mode[:, 2])


@pytest.mark.full
def test_trot_conditions_and_equilibrium(trot):
    step, mm, le = trot
    lab = {name: i for i, name in enumerate(step.labels) if name}
    for sol in (mm, le):
        assert sol.converged.all()
        # D: the released foot's force is zero; A: the preload is the requested compression.
        assert np.linalg.norm(sol.forces_foot[lab["D"], 1]) <= 1e-6
        assert sol.forces_foot[lab["A"], 1, 2] == pytest.approx(0.3, abs=1e-9)
        for i in range(step.n_samples):
            assert _equilibrium_residual(ROBOT, step, i, sol.forces_body[i], sol.tail_force[i]) <= 1e-8
            # No swinging foot carries force; every attached foot's force is inside its limit surface.
            A, p = (np.asarray(v) for v in ADH15.rows())
            for j in range(4):
                ff = _rot(step.foot_angles_deg[i, j]).T @ sol.forces_body[i, j]
                if step.mode[i, j] == gait.SWING:
                    assert np.abs(ff).max() <= 1e-9
                else:
                    assert np.min(A @ ff - p) >= -1e-9
            # margin is the margin the reported forces hold.
            held = _held_margin(ADH15, step, i, sol.forces_body[i], sol.tail_force[i], True)
            assert sol.margin[i] == pytest.approx(held, abs=1e-12)
    # C-D: the released foot's force shrinks inside its limit surface to the origin.
    rel = step.mode[:, 1] == gait.RELEASE
    norms = np.linalg.norm(mm.forces_foot[rel, 1], axis=1)
    assert norms[-1] <= 1e-6 and np.all(norms[:-1] > 0)


def test_max_margin_equals_highs_within_gap(trot):
    step, mm, _ = trot
    for i in range(step.n_samples):
        d_star, _, _ = ref.lp_step_margin(ROBOT, ADH15, step, i, lateral_internal=False)
        # Barrier duality gap: d* - m/t <= d_t <= (margin of the forces) <= d*.
        assert d_star - mm.gap_bound[i] - 1e-9 <= mm.value[i] <= mm.margin[i] <= d_star + 1e-9


def test_least_effort_below_max_margin_and_above_floor(trot):
    step, mm, le = trot
    assert np.all(le.effort <= mm.effort + le.gap_bound)
    assert np.all(le.margin >= 0.08 - 1e-6)  # the floor, to the barrier's centring (slack > 0 exactly)


def test_least_effort_against_highs_qp_within_gap(trot):
    """Reference: HiGHS' QP solver (highspy, active set, feasibility tolerances 1e-10) on the same
    QP, at every sample of the trot. The exact optimum lies below the barrier's least effort by at
    most its gap bound (m/t, N^2); 1e-7 N^2 of slack covers HiGHS' 1e-10 tolerances times forces
    of a few N. The QP's forces hold the floor and equilibrium as HiGHS reports them (1e-8)."""
    step, _, le = trot
    le = jax.tree_util.tree_map(np.asarray, le)
    for i in range(step.n_samples):
        eff, fb, status = ref.highs_qp_step_effort(ROBOT, ADH15, step, i, 0.08, lateral_internal=False)
        assert status == "Optimal", (i, status)
        assert eff - 1e-7 <= le.effort[i] <= eff + le.gap_bound[i] + 1e-7, (i, le.effort[i], eff)
        assert np.all(np.isfinite(fb))


@pytest.mark.full
def test_random_cases_against_highs_and_trust_constr():
    rng = np.random.default_rng(20261213)
    robot = random_robot(rng, n_feet=4, tail=True)
    step = random_step(rng, robot, 10, lateral_internal=True)
    mm = jax.tree_util.tree_map(np.asarray, gait.max_margin(robot, ADH15, step))
    # A flagged sample is one whose release bounds admit no force at all: HiGHS agrees it is infeasible.
    for i in np.nonzero(~mm.converged)[0]:
        assert mm.status[i] == 1 and np.isnan(mm.margin[i])
        assert np.all(np.isnan(mm.forces_body[i])) and np.isnan(mm.tail_force[i])  # no force is reported
        assert np.isnan(ref.lp_step_margin(robot, ADH15, step, int(i))[0])
    keep = np.nonzero(mm.converged)[0]
    assert len(keep) >= 6
    step = step.take(keep)
    mm = jax.tree_util.tree_map(lambda a: a[keep], mm)
    floor = mm.margin - rng.uniform(0.02, 0.3, step.n_samples)
    le = jax.tree_util.tree_map(np.asarray, gait.least_effort(robot, ADH15, step, floor))
    assert le.converged.all()
    for i in range(step.n_samples):
        d_star, _, _ = ref.lp_step_margin(robot, ADH15, step, i)
        assert d_star - mm.gap_bound[i] - 1e-9 <= mm.value[i] <= mm.margin[i] <= d_star + 1e-9
        eff, _, res = ref.qp_step_effort(robot, ADH15, step, i, float(floor[i]))
        # The barrier's effort is within m/t = 2e-5 N^2 above the optimum; trust-constr is
        # converged to 1e-12 in gradient. 1e-4 relative leaves room for both.
        assert abs(le.effort[i] - eff) <= 1e-4 * max(eff, 1e-2), (i, le.effort[i], eff)
        exact, _, status = ref.highs_qp_step_effort(robot, ADH15, step, i, float(floor[i]))
        assert status == "Optimal" and exact - 1e-7 <= le.effort[i] <= exact + le.gap_bound[i] + 1e-7
        assert le.effort[i] <= mm.effort[i] + le.gap_bound[i]
        assert _equilibrium_residual(robot, step, i, le.forces_body[i], le.tail_force[i]) <= 1e-8


@pytest.mark.full
def test_least_effort_gradients_match_finite_differences(trot):
    step, _, _ = trot
    i = step.labels.index("A")
    one = step.take([i])

    def effort(fp, floor):
        return gait.least_effort(ROBOT, ADH15, one.replace(foot_positions=fp), floor, lateral_internal=False).value[0]

    fp0 = jnp.asarray(one.foot_positions)
    g_fp, g_floor = jax.grad(effort, argnums=(0, 1))(fp0, 0.08)
    # Central differences of the smooth barrier optimum (step 1e-6 m, 1e-6 N): the
    # truncation error (h^2 times a curvature of order t = 1e6 at active rows) is ~1e-6.
    h = 1e-6
    fd_floor = (float(effort(fp0, 0.08 + h)) - float(effort(fp0, 0.08 - h))) / (2 * h)
    assert float(g_floor) == pytest.approx(fd_floor, rel=1e-4)
    for j, c in [(0, 1), (1, 2), (3, 0)]:
        d = jnp.zeros_like(fp0).at[0, j, c].set(h)
        fd = (float(effort(fp0 + d, 0.08)) - float(effort(fp0 - d, 0.08))) / (2 * h)
        assert float(g_fp[0, j, c]) == pytest.approx(fd, rel=1e-4, abs=1e-4)


def test_tradeoff_is_increasing_and_matches_single_solves(trot):
    step, mm, _ = trot
    i = step.labels.index("C")
    one = step.take([i])
    floors = np.linspace(0.0, 0.95 * mm.margin[i], 5)
    tr = gait.tradeoff(ROBOT, ADH15, one, floors, lateral_internal=False)
    eff = np.asarray(tr.effort[0])
    assert np.all(np.diff(eff) >= -1e-5)  # a higher floor never costs less effort (to the gap bound)
    single = gait.least_effort(ROBOT, ADH15, one, floors[2], lateral_internal=False)
    assert float(single.effort[0]) == pytest.approx(eff[2], rel=1e-12)


def test_unreachable_floor_is_flagged_not_wrong(trot):
    step, mm, _ = trot
    le = gait.least_effort(ROBOT, ADH15, step, mm.margin + 0.05, lateral_internal=False)
    assert np.all(np.asarray(le.status) == 2)
    assert np.all(np.isnan(np.asarray(le.effort))) and not np.any(np.asarray(le.converged))
    assert np.all(np.isnan(np.asarray(le.forces_foot)))


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(release=lambda s: s.release + 2.0), r"Step\.release must lie in \[0, 1\]"),
        (dict(mode=lambda s: s.mode + 7), r"Step\.mode must hold integers"),
        (dict(com_accel=lambda s: s.com_accel + np.array([1.0, 0.0, 0.0])), r"Step\.com_accel\[0, 0\].*lateral"),
        (dict(incline_deg=lambda s: s.incline_deg + 300.0), r"Step\.incline_deg must lie in \[-180, 180\]"),
        (dict(foot_angles_deg=lambda s: s.foot_angles_deg * np.nan), r"Step\.foot_angles_deg must be finite"),
        (dict(mode=lambda s: np.where(np.arange(4) < 3, gait.SWING, gait.STANCE) + 0 * s.mode), r"singular layout"),
    ],
)
def test_bad_steps_name_the_field(change, match):
    step = gait.trot_step(ROBOT, samples_per_phase=1)
    ((k, f),) = change.items()
    bad = step.replace(**{k: f(step)})
    with pytest.raises(ValueError, match=match):
        gait.max_margin(ROBOT, ADH15, bad, lateral_internal=False)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(duty_factor=0.4), r"duty_factor must lie in \(0\.5, 1\)"),
        (dict(preload=-1.0), r"preload must be >= 0 N"),
        (dict(stride_hz=0.0), r"stride_hz must be > 0 Hz"),
        (dict(preload_fraction=0.2), r"preload_fraction must lie in"),
        (dict(pairs=((0, 1), (1, 3))), r"pairs must name distinct feet"),
        (dict(velocity_ripple=2.0), r"velocity_ripple must lie in \[0, 1\]"),
    ],
)
def test_bad_trot_arguments_name_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        gait.trot_step(ROBOT, **kw)


def test_nan_floor_is_refused():
    step = gait.trot_step(ROBOT, samples_per_phase=1)
    with pytest.raises(ValueError, match="floor must be finite"):
        gait.least_effort(ROBOT, ADH15, step, np.nan, lateral_internal=False)
