"""Numerical IK (prosthand.ik) and fingertip plans (prosthand.fingertips): against the closed form,
finite differences, the task Jacobian and the joint limits."""

from __future__ import annotations

import numpy as np
import pytest

import prosthand
from prosthand import kinematics as kin
from prosthand.errors import ConfigError, WorkspaceError
from prosthand.experiment import build_plan
from prosthand.config import from_dict
from prosthand.fingertips import (FingertipPlan, FingertipScenario, FingertipTarget, default_fingertip_scenario,
                                  LIMIT_MARGIN, fingertip_plan, start_posture)
from prosthand.ik import InverseKinematics
from prosthand.planning import paper_plan

TIMES = np.linspace(0.0, 20.0, 2001)  # the paper's plan samples (every 10 ms)


@pytest.fixture(scope="module")
def closed(hand):
    return paper_plan(hand)


@pytest.fixture(scope="module")
def numerical(hand):
    return paper_plan(hand, ik="numerical")


@pytest.fixture(scope="module")
def allegro_plan(allegro):
    return fingertip_plan(allegro, {"limits": "respect"})


def test_numerical_ik_equals_the_closed_form_on_the_papers_samples(hand, closed):
    """Each digit's tip placement from the closed form's cubics, solved by Pinocchio IK at every 4th sample."""
    times = TIMES[::4]
    for name, chain in closed.chains.items():
        x = closed.cubics[name].sample(times)[0]
        if chain.n == 3:
            positions, rotations = kin.pose_to_hand(chain, x)
        else:
            positions, rotations = kin.plane_to_hand(chain, x, float(np.sum(chain.axial_offsets))), None
        solver = InverseKinematics(hand, [chain.tip_frame], [chain.n == 3], limits=False)
        start = 0.5 * (hand.lower + hand.upper)
        q, residual = solver.track(positions[:, None], None if rotations is None else rotations[:, None], start)
        cols = list(chain.joint_indices)
        np.testing.assert_allclose(q[:, cols], closed.sample(times)[0][:, cols], rtol=0, atol=1e-9)
        assert residual.max() < 1e-11


def test_numerical_paper_plan_equals_the_closed_form(hand, closed, numerical):
    q, v, a = numerical.sample(TIMES + 0.003)  # between the IK knots too
    q_ref, v_ref, a_ref = closed.sample(TIMES + 0.003)
    np.testing.assert_allclose(q, q_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-7)  # rad/s: the spline's derivative
    np.testing.assert_allclose(a, a_ref, rtol=0, atol=1e-5)  # rad/s^2
    assert [str(x) for x in numerical.limit_report(hand)] == [str(x) for x in closed.limit_report(hand)]


def test_ik_keeps_the_limits_and_says_what_it_misses(hand, closed):
    chain = closed.chains["little"]
    solver = InverseKinematics(hand, [chain.tip_frame], [True])
    positions, rotations = kin.pose_to_hand(chain, closed.cubics["little"].sample(0.0)[0])  # little_dip < 0
    solution = solver.solve(positions, rotations, 0.5 * (hand.lower + hand.upper))
    assert not solution.converged and solution.residual > 1e-5
    assert np.all(solution.q >= hand.lower) and np.all(solution.q <= hand.upper)


def test_fingertip_plan_follows_the_cartesian_cubics(allegro, allegro_plan):
    """Forward kinematics of the plan against the fingertip cubics, at and between knots."""
    t = np.linspace(0.0, 20.0, 157)
    q = allegro_plan.sample(t)[0]
    for d, (x, _, _) in allegro_plan.task_sample(t).items():
        reached = np.array([allegro.fingertip_positions(qi)[d] for qi in q])
        np.testing.assert_allclose(reached, x, rtol=0, atol=1e-6)  # m: the spline between 40 ms knots
    knots = allegro_plan.knots
    for d, (x, _, _) in allegro_plan.task_sample(knots[::25]).items():
        reached = np.array([allegro.fingertip_positions(qi)[d] for qi in allegro_plan.sample(knots[::25])[0]])
        np.testing.assert_allclose(reached, x, rtol=0, atol=1e-9)  # at the knots: the IK itself


def test_fingertip_plan_rates_are_consistent(allegro, allegro_plan):
    """qd' against central differences of qd, and J qd' = x', J qd'' + J' qd' = x'' (J' qd' by differences)."""
    t, h = np.linspace(0.5, 19.5, 23), 1e-4
    q, v, a = allegro_plan.sample(t)
    qp, vp, _ = allegro_plan.sample(t + h)
    qm, vm, _ = allegro_plan.sample(t - h)
    np.testing.assert_allclose(v, (qp - qm) / (2 * h), rtol=0, atol=1e-7)
    np.testing.assert_allclose(a, (vp - vm) / (2 * h), rtol=0, atol=1e-6)
    solver = allegro_plan.solver
    task = allegro_plan.task_sample(t)
    xd = np.concatenate([task[d][1] for d in allegro_plan.scenario.digits], axis=1)
    xdd = np.concatenate([task[d][2] for d in allegro_plan.scenario.digits], axis=1)
    for i in range(t.size):
        jac = solver.jacobian(q[i])
        jdot_v = (solver.jacobian(q[i] + h * v[i]) - solver.jacobian(q[i] - h * v[i])) / (2 * h) @ v[i][solver.joints]
        scale = np.abs(xd).max()
        np.testing.assert_allclose(jac @ v[i][solver.joints], xd[i], rtol=0, atol=1e-3 * scale)
        np.testing.assert_allclose(jac @ a[i][solver.joints] + jdot_v, xdd[i], rtol=0, atol=2e-2 * np.abs(xdd).max())


def test_default_fingertip_plan_stays_inside_the_limits(allegro, allegro_plan):
    assert allegro_plan.limit_report(allegro) == []
    q0 = allegro_plan.sample(0.0)[0][0]
    scenario = default_fingertip_scenario(allegro)
    for d, tip in allegro.fingertip_positions(q0).items():
        np.testing.assert_allclose(tip, scenario.digits[d].start, atol=1e-9)


def test_fingertip_plan_from_config_and_its_errors(allegro, hand):
    plan, kind = build_plan(allegro, from_dict({"plan": {"kind": "fingertip", "tf": 2.0,
                                                         "joint_4.0": {"end": [0.02, 0.0, 0.12]}}}))
    assert kind == "fingertip" and plan.tf == 2.0 and plan.scenario.digits["joint_4.0"].end == (0.02, 0.0, 0.12)
    with pytest.raises(ConfigError, match=r"plan.joint_4.0.end: expected three finite numbers"):
        build_plan(allegro, from_dict({"plan": {"kind": "fingertip", "joint_4.0": {"end": [0.02, 0.0]}}}))
    with pytest.raises(ConfigError, match="plan.kind: expected one of paper, fingertip, joint-cubic"):
        from_dict({"plan": {"kind": "cartesian"}})
    with pytest.raises(ConfigError, match="plan.ik: chooses the paper plan's IK"):
        from_dict({"plan": {"kind": "fingertip", "ik": "numerical"}})
    far = {"start": [0.0, 0.0, 0.1], "end": [0.0, 0.0, 0.30]}  # 0.30 m: beyond the finger's reach
    with pytest.raises(WorkspaceError, match=r"digit 'joint_4.0': fingertip target .* cannot be reached at all "
                                             r"\(the nearest posture misses it by"):
        build_plan(allegro, from_dict({"plan": {"kind": "fingertip", "tf": 1.0, "limits": "report", "joint_4.0": far}}))
    moved, _ = build_plan(allegro, from_dict({"plan": {"kind": "fingertip", "tf": 1.0, "joint_4.0": far}}))
    reach = np.linalg.norm(np.array(moved.scenario.digits["joint_4.0"].end))
    assert moved.moved["joint_4.0"][1] == pytest.approx(np.linalg.norm(np.array(far["end"]) - moved.scenario.digits[
        "joint_4.0"].end)) and reach < 0.30 and moved.limit_report(allegro) == []
    with pytest.raises(ConfigError, match="plan.kind: .* lacks the paper's digits"):
        build_plan(allegro, from_dict({"plan": {"kind": "paper"}}))
    for key, value in (("ik", "numerical"), ("limits", "respect")):  # not silently dropped for the joint cubic
        with pytest.raises(ConfigError, match=rf"plan.{key}: chooses how the paper's plan is solved, .* gets a "
                                              r"joint-space cubic instead .* set plan.kind = \"fingertip\""):
            build_plan(allegro, from_dict({"plan": {key: value}}))
    paper_fingertips, _ = build_plan(hand, from_dict({"plan": {"kind": "fingertip", "tf": 1.0}}))
    assert set(paper_fingertips.cubics) == set(hand.digits)


def test_ik_input_errors_name_what_is_wrong(hand):
    from prosthand.errors import InputError
    with pytest.raises(InputError, match="'index_tipp' is not a link or joint of .*fingertips: "):
        InverseKinematics(hand, ["index_tipp"])
    with pytest.raises(InputError, match=r"orientation: expected one flag per frame \(2\), got 1"):
        InverseKinematics(hand, ["index_tip", "thumb_tip"], [True])
    solver = InverseKinematics(hand, ["index_tip"])
    with pytest.raises(InputError, match=r"positions: expected \(1, 3\) finite positions"):
        solver.solve([[0.0, np.nan, 0.1]])
    with pytest.raises(InputError, match="guess: expected a configuration inside the joint limits"):
        solver.solve([[0.0, 0.0, 0.1]], guess=hand.upper + 0.1)
    inside = InverseKinematics(hand, ["index_tip"], margin=1e-3)  # a guess on a limit: moved onto the margin
    tip = hand.fingertip_positions(0.5 * (hand.lower + hand.upper))["index"]
    solution = inside.solve([tip], guess=hand.lower)
    assert solution.converged and np.all(solution.q[inside.joints] >= hand.lower[inside.joints] + 1e-3 - 1e-15)


def _link(name: str) -> str:
    return (f'<link name="{name}"><inertial><origin xyz="0.025 0 0"/><mass value="0.01"/>'
            '<inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>')


def _two_link_finger(tmp_path):
    """A planar finger of two 50 mm links: its fingertip reaches the base point only stretched back (q2 = pi)."""
    (tmp_path / "two.urdf").write_text(
        '<?xml version="1.0"?><robot name="two"><link name="base"/>' + _link("l1") + _link("l2") + '<link name="tip"/>'
        '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>'
        '<limit lower="-3.14" upper="3.14" effort="1" velocity="10"/></joint>'
        '<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.05 0 0"/>'
        '<axis xyz="0 0 1"/><limit lower="-3.1415" upper="3.1415" effort="1" velocity="10"/></joint>'
        '<joint name="t" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0.05 0 0"/></joint></robot>')
    return prosthand.load_hand(tmp_path / "two.urdf")


def test_a_change_of_ik_branch_between_knots_is_refused(tmp_path):
    """A straight fingertip path through the base point: j1 must turn by pi there (the IK jumps between two
    knots); the plan is refused, naming the digit and the interval. 10 mm beside it the plan follows the path."""
    finger = _two_link_finger(tmp_path)
    digit = next(iter(finger.digits))

    def plan(y):
        target = FingertipTarget((0.03, y, 0.0), (-0.03, y, 0.0))
        return FingertipPlan(finger, FingertipScenario(0.0, 2.0, {digit: target}), limits="report")

    with pytest.raises(WorkspaceError, match=rf"digit '{digit}': between the IK knots at 1 s and 1.04 s the joint "
                                             r"path misses the fingertip target by .* mm \(j1 moves"):
        plan(0.0)
    beside = plan(0.01)
    t = np.linspace(0.0, 2.0, 1001)
    reached = np.array([finger.fingertip_positions(q)[digit] for q in beside.sample(t)[0]])
    np.testing.assert_allclose(reached, beside.task_sample(t)[digit][0], rtol=0, atol=1e-6)  # m


def test_a_one_joint_hand_with_a_short_slider_gets_its_fingertip_plan(tmp_path):
    """nv = 1 (Pinocchio's Jacobian comes back as a vector) and a 1 mm prismatic range (the IK margin is capped
    at 1 % of a range): the default plan runs from 25 % to 75 % of the range, the carriage's x."""
    (tmp_path / "slider.urdf").write_text(
        '<?xml version="1.0"?><robot name="slider"><link name="base"/>'
        '<link name="carriage"><inertial><mass value="0.1"/>'
        '<inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<joint name="slide" type="prismatic"><parent link="base"/><child link="carriage"/>'
        '<axis xyz="1 0 0"/><limit lower="0" upper="0.001" effort="1" velocity="1"/></joint></robot>')
    slider = prosthand.load_hand(tmp_path / "slider.urdf")
    plan = fingertip_plan(slider, {"tf": 1.0})
    t = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(plan.sample(t)[0][:, 0], 0.00025 + 0.0005 * (3 * t**2 - 2 * t**3), rtol=0, atol=1e-12)
    assert plan.moved == {"slide": [0.0, 0.0]} and plan.limit_report(slider) == []


def test_end_rates_follow_the_ik_path_on_a_redundant_digit(allegro):
    """A non-zero end velocity on a 4-joint finger: the spline's end rate meets J q' = x' and is the IK path's
    own rate (one-sided differences of IK solves before tf), not merely the least-norm J^+ x'."""
    twist = np.array([0.0, 0.01, 0.01])  # m/s
    plan = fingertip_plan(allegro, {"tf": 2.0, "joint_4.0": {"end_velocity": twist.tolist()}})
    solver, q_end = plan.solver, plan.knot_angles[-1]
    rate = plan.sample(2.0)[1][0]
    tip = list(plan.scenario.digits).index("joint_4.0")
    np.testing.assert_allclose(solver.jacobian(q_end) @ rate[solver.joints],
                               np.concatenate([twist if k == tip else np.zeros(3) for k in range(4)]), atol=1e-12)
    d, qs = 5e-3, [q_end]
    for step in (1, 2):
        targets = np.stack([plan.cubics[x].sample(2.0 - step * d)[0][0] for x in plan.scenario.digits])
        qs.append(solver.solve(targets, guess=qs[-1], max_iterations=5000).q)
    ik_rate = (3 * qs[0] - 4 * qs[1] + qs[2]) / (2 * d)
    least_norm = np.linalg.lstsq(solver.jacobian(q_end), solver.jacobian(q_end) @ rate[solver.joints], rcond=None)[0]
    assert np.abs(least_norm - ik_rate[solver.joints]).max() > 2e-3  # the two differ here: the test can tell
    np.testing.assert_allclose(rate, ik_rate, rtol=0, atol=5e-4)  # rad/s


def test_reachable_end_points_are_kept(allegro):
    """End points that postures inside the limits reach (forward kinematics of seeded random postures, each
    more than the IK's margin inside every limit) are not moved by limits = "respect" (a joint fit of all digits from
    the start posture stalled on the last of these and moved its end by 5 mm)."""
    rng = np.random.default_rng(1)
    postures = [allegro.random_configuration(rng) for _ in range(5)]
    scenario = default_fingertip_scenario(allegro, 0.0, 2.0)
    for q in postures:
        assert np.all(q - allegro.lower > 2e-3) and np.all(allegro.upper - q > 2e-3)  # beyond the IK's margin
        ends = allegro.fingertip_positions(q)
        targets = {d: FingertipTarget(scenario.digits[d].start, tuple(ends[d])) for d in allegro.digits}
        moved = FingertipPlan._moved_inside(allegro, FingertipScenario(0.0, 2.0, targets), list(allegro.digits),
                                            start_posture(allegro))[1]
        assert max(max(v) for v in moved.values()) <= 1e-9


def test_a_spline_rounding_a_corner_beyond_a_limit_is_replanned_further_inside(allegro):
    """Ends from a seeded random posture, 2 s: a joint reaches its limit mid-path and the spline through the
    knots (IK 0.001 rad inside) overshoots by 0.1 deg; the IK is re-run further inside, and the plan stays
    inside every limit on a 0.1 ms grid."""
    rng = np.random.default_rng(1)
    q = [allegro.random_configuration(rng) for _ in range(9)][-1]
    ends = allegro.fingertip_positions(q)
    plan = fingertip_plan(allegro, {"tf": 2.0, **{d: {"end": ends[d].tolist()} for d in allegro.digits}})
    assert plan.solver.margin_used > LIMIT_MARGIN  # it was widened
    angles = plan.sample(np.linspace(0.0, 2.0, 20001))[0]
    assert np.all(angles >= allegro.lower) and np.all(angles <= allegro.upper)
    assert max(max(v) for v in plan.moved.values()) <= 1e-9  # the ends were reachable: kept
