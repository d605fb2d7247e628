"""Cubic plans against their boundary conditions, the paper's joint references against finite
differences and the kinematics, the limit report, the scenario's dict form."""

from __future__ import annotations

import math

import numpy as np
import pytest

import prosthand
from prosthand import ConfigError, InputError, WorkspaceError
from prosthand import kinematics as kin
from prosthand.crosscheck import finite_difference_rates
from prosthand.dynamics import planar_chains
from prosthand.planning import PAPER, DigitTarget, JointCubicPlan, PaperScenario, cubic, paper_plan


@pytest.fixture(scope="module")
def plan(hand):
    return paper_plan(hand)


def test_cubic_meets_its_boundary_conditions(rng):
    t0, tf = 3.5, 7.25
    p0, v0, pf, vf = rng.uniform(-2, 2, (4, 5))
    c = cubic(t0, tf, p0, v0, pf, vf)
    p, v, a = c.sample([t0, tf])
    np.testing.assert_allclose(p, [p0, pf], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(v, [v0, vf], rtol=1e-13, atol=1e-13)
    # Omega of eqs. (4)-(7) solves T Omega = Phi and gives the same polynomial in t.
    t_matrix = np.array([[1, t0, t0**2, t0**3], [0, 1, 2 * t0, 3 * t0**2], [1, tf, tf**2, tf**3],
                         [0, 1, 2 * tf, 3 * tf**2]])
    np.testing.assert_allclose(t_matrix @ c.omega, [p0, v0, pf, vf], rtol=1e-10, atol=1e-10)
    t = np.linspace(t0, tf, 101)
    powers = np.vander(t, 4, increasing=True)
    p, v, a = c.sample(t)
    np.testing.assert_allclose(p, powers @ c.omega, rtol=1e-9, atol=1e-9)
    # Velocity and acceleration are the derivatives of the position (central differences inside).
    h, inside = 1e-5, t[1:-1]
    np.testing.assert_allclose(v[1:-1], (c.sample(inside + h)[0] - c.sample(inside - h)[0]) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(a[1:-1], (c.sample(inside + h)[1] - c.sample(inside - h)[1]) / (2 * h), atol=1e-6)
    # Before t0 and after tf: held at the end points, at rest.
    p, v, a = c.sample([t0 - 1.0, tf + 1.0])
    np.testing.assert_array_equal(p, [p0, pf])
    np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_array_equal(a, 0.0)


def test_zero_velocity_cubic_is_the_smoothstep():
    c = cubic(0.0, 20.0, 1.0, 0.0, 3.0, 0.0)
    s = np.linspace(0, 1, 11)
    np.testing.assert_allclose(c.sample(20 * s)[0][:, 0], 1 + 2 * (3 * s**2 - 2 * s**3), rtol=1e-15)


def test_cubic_refuses_bad_input():
    with pytest.raises(InputError, match="t0 < tf"):
        cubic(1.0, 1.0, 0, 0, 1, 0)
    with pytest.raises(InputError, match="pf"):
        cubic(0.0, 1.0, [0, 0], [0, 0], [1, np.nan], [0, 0])
    with pytest.raises(InputError, match="v0"):
        cubic(0.0, 1.0, [0, 0], [0, 0, 0], [1, 1], [0, 0])


def test_paper_plan_reaches_table_1(hand, plan):
    chains = planar_chains(hand)
    for name, chain in chains.items():
        target, idx = PAPER.digits[name], list(chain.joint_indices)
        q = plan.sample([0.0, 20.0])[0][:, idx]
        reached = kin.forward(chain, q)[:, :target.dimension]
        np.testing.assert_allclose(reached, [target.task_start(), target.task_end()], atol=1e-14)
        assert set(kin.elbow_of(chain, q)) == {target.elbow}


def test_paper_plan_rates_are_the_derivatives_of_its_path(hand, plan):
    """qd' and qd'' against 8th-order central differences of qd and of qd' over the plan."""
    step = 2.5e-3 * 20.0
    t = np.linspace(4 * step, 20.0 - 4 * step, 1000)
    _, v, a = plan.sample(t)
    fd_v, fd_a = finite_difference_rates(plan, t, step)
    np.testing.assert_allclose(v, fd_v, rtol=0, atol=1e-10 * np.abs(v).max())
    np.testing.assert_allclose(a, fd_a, rtol=0, atol=1e-10 * np.abs(a).max())
    # and they satisfy the differential kinematics they come from: J qd' = xd', J qd'' + J' qd' = xd''.
    q = plan.sample(t)[0]
    for name, chain in planar_chains(hand).items():
        idx = list(chain.joint_indices)
        x, xd, xdd = plan.task_sample(t)[name]
        jac = kin.task_jacobian(chain, q[:, idx])
        np.testing.assert_allclose(np.einsum("bij,bj->bi", jac, v[:, idx]), xd, atol=1e-15)
        jd = kin.task_jacobian_dot(chain, q[:, idx], v[:, idx])
        np.testing.assert_allclose(np.einsum("bij,bj->bi", jac, a[:, idx]) + np.einsum("bij,bj->bi", jd, v[:, idx]),
                                   xdd, atol=1e-16)


def test_sample_shapes_and_holds(hand, plan):
    q, v, a = plan.sample(1.0)
    assert q.shape == v.shape == a.shape == (1, hand.nq)
    q, v, a = plan.sample(np.linspace(-1.0, 21.0, 7))
    assert q.shape == (7, hand.nq)
    np.testing.assert_array_equal(v[[0, -1]], 0.0)
    np.testing.assert_array_equal(a[[0, -1]], 0.0)
    np.testing.assert_array_equal(q[0], plan.sample(0.0)[0][0])
    assert plan.joint_names == hand.joint_names and (plan.t0, plan.tf) == (0.0, 20.0)


def test_limit_report_shows_the_little_dip(hand, plan):
    """docs/model.md, Table 1: the little DIP starts at -1.85 deg (limit 0) and ends at 84.06 deg (limit 80)."""
    report = plan.limit_report(hand)
    assert [(v.joint, v.bound) for v in report] == [("little_dip", "lower"), ("little_dip", "upper")]
    low, high = report
    assert math.degrees(low.worst_excess) == pytest.approx(1.85, abs=0.006) and low.t_start == 0.0
    assert math.degrees(high.worst_excess) == pytest.approx(4.06, abs=0.006) and high.t_end == 20.0
    dip = hand.joint_names.index("little_dip")
    # The interval ends are where the reference crosses the limit; nothing was clamped.
    assert plan.sample(low.t_end)[0][0, dip] == pytest.approx(0.0, abs=1e-8)
    assert plan.sample(high.t_start)[0][0, dip] == pytest.approx(hand.upper[dip], abs=1e-8)
    assert plan.sample(0.0)[0][0, dip] == pytest.approx(-low.worst_excess, rel=1e-12)
    assert "little_dip" in str(high) and "80.00 deg" in str(high)


def test_joint_cubic_plan_on_any_urdf(allegro):
    q0 = 0.5 * (allegro.lower + allegro.upper)
    qf = q0 + 0.25 * (allegro.upper - allegro.lower)
    plan = JointCubicPlan(allegro.joint_names, q0, qf, 0.0, 2.0)
    q, v, a = plan.sample(np.array([0.0, 1.0, 2.0]))
    np.testing.assert_allclose(q[[0, 2]], [q0, qf], atol=1e-15)
    np.testing.assert_allclose(q[1], 0.5 * (q0 + qf), atol=1e-15)
    np.testing.assert_allclose(v[[0, 2]], 0.0, atol=1e-15)
    assert plan.limit_report(allegro) == []
    beyond = qf.copy()
    beyond[3] = allegro.upper[3] + 0.1
    report = JointCubicPlan(allegro.joint_names, q0, beyond, 0.0, 2.0).limit_report(allegro)
    assert len(report) == 1 and report[0].joint == allegro.joint_names[3] and report[0].bound == "upper"
    assert report[0].worst_excess == pytest.approx(0.1, rel=1e-12) and report[0].t_end == 2.0
    with pytest.raises(InputError, match="q0"):
        JointCubicPlan(allegro.joint_names, q0[:3], qf, 0.0, 2.0)


def test_limit_report_of_a_prismatic_joint_is_in_millimetres(tmp_path):
    """A slider driven 5 mm past its 20 mm limit: reported in metres, printed in mm (not degrees)."""
    (tmp_path / "slider.urdf").write_text(
        '<?xml version="1.0"?><robot name="slider"><link name="base"/>'
        '<link name="carriage"><inertial><mass value="0.1"/>'
        '<inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<joint name="slide" type="prismatic"><parent link="base"/><child link="carriage"/>'
        '<axis xyz="1 0 0"/><limit lower="0" upper="0.02" effort="1" velocity="1"/></joint></robot>')
    hand = prosthand.load_hand(tmp_path / "slider.urdf")
    report = JointCubicPlan(hand.joint_names, [0.0], [0.025], 0.0, 1.0).limit_report(hand)
    assert len(report) == 1 and report[0].prismatic and report[0].bound == "upper"
    assert report[0].worst_excess == pytest.approx(0.005, rel=1e-12)
    assert "20.00 mm" in str(report[0]) and "5.00 mm" in str(report[0]) and "deg" not in str(report[0])


def test_scenario_from_dict():
    table = {"tf": 10.0, "index": {"end": [0.02, 0.06], "phi_end_deg": 150.0},
             "thumb": {"start_velocity": [0.001, 0.0]}}
    s = PaperScenario.from_dict(table)
    assert s.tf == 10.0 and s.t0 == 0.0
    assert s.digits["index"].end == (0.02, 0.06) and s.digits["index"].phi_end == pytest.approx(math.radians(150))
    assert s.digits["index"].start == PAPER.digits["index"].start  # left out: the paper's
    assert s.digits["thumb"].start_velocity == (0.001, 0.0)
    assert PaperScenario.from_dict(PAPER.to_dict()) == PAPER
    assert PaperScenario.from_dict({}) == PAPER


@pytest.mark.parametrize("table, key", [
    ({"index": {"ends": [0, 0]}}, "plan.index.ends"),
    ({"index": {"phi_end": 1.0, "phi_end_deg": 50.0}}, "plan.index.phi_end"),
    ({"index": {"elbow": "left"}}, "plan.index.elbow"),
    ({"thumb": {"end": [0.1]}}, "plan.thumb.end"),
    ({"thumb": {"end_velocity": [0, 0, 0]}}, "plan.thumb.end_velocity"),
    ({"tf": -1.0}, "plan.tf"),
    ({"tf": "20"}, "plan.tf"),
    ({"wrist": {"start": [0, 0]}}, "plan.wrist.end"),
])
def test_scenario_errors_name_the_key(table, key):
    with pytest.raises(ConfigError) as info:
        PaperScenario.from_dict(table)
    assert info.value.key == key


def test_paper_plan_errors(hand):
    with pytest.raises(WorkspaceError, match="digit 'thumb'"):
        paper_plan(hand, PaperScenario.from_dict({"thumb": {"end": [0.1, 0.06]}}))
    digits = dict(PAPER.digits)
    del digits["ring"]
    with pytest.raises(ConfigError, match="no target for digit 'ring'"):
        paper_plan(hand, PaperScenario(0.0, 20.0, digits))
    digits["ring"], digits["wrist"] = PAPER.digits["ring"], PAPER.digits["ring"]
    with pytest.raises(ConfigError, match="has no digit 'wrist'"):
        paper_plan(hand, PaperScenario(0.0, 20.0, digits))
    del digits["wrist"]
    digits["thumb"] = DigitTarget((0.035, 0.06), (0.0495, 0.06), 0.1, 0.2, "up")
    with pytest.raises(ConfigError, match="2 links"):
        paper_plan(hand, PaperScenario(0.0, 20.0, digits))
    digits["thumb"] = DigitTarget((0.08, 0.0), (0.04, 0.04), elbow="up")  # starts stretched out: singular
    with pytest.raises(WorkspaceError, match="thumb"):
        paper_plan(hand, PaperScenario(0.0, 20.0, digits))


def test_joint_references_are_continuous_across_pi(pendulum):
    """A path on which joint 1 passes +-pi: IK wraps its angles, the plan's qd does not."""
    chain = planar_chains(pendulum)["joint"]
    start, end = np.radians([[170.0, 40.0], [-170.0, 40.0]])
    (x0, y0, _), (x1, y1, _) = kin.forward(chain, np.array([start, end]))
    plan = paper_plan(pendulum, PaperScenario(0.0, 1.0, {"joint": DigitTarget((x0, y0), (x1, y1), elbow="down")}))
    t = np.linspace(0.0, 1.0, 2001)
    q, v, _ = plan.sample(t)
    np.testing.assert_allclose(q[0], start, atol=1e-12)
    assert np.max(np.abs(np.diff(q, axis=0))) < 1e-2 and q[-1, 0] > math.pi  # went on, through pi
    inside = t[(t > 0.02) & (t < 0.98)]
    fd, _ = finite_difference_rates(plan, inside, 2.5e-3)
    np.testing.assert_allclose(plan.sample(inside)[1], fd, atol=1e-10 * np.abs(v).max())


@pytest.mark.parametrize("t_in, t_out, expected", [(0.0, 0.8, 0.3), (0.65, 0.35, 0.5)])
def test_the_limit_crossing_search_finds_the_crossing_nearest_t_in(t_in, t_out, expected):
    """Brackets in either direction (an interval's start, its end); beyond on [0.3, 0.5] and [0.7, 1], so
    the first bracket holds three crossings: the one nearest t_in is found, to the tolerance."""
    from prosthand.planning import _bisect

    def beyond(t):
        t = np.asarray(t, dtype=float)
        return ((t >= 0.3) & (t <= 0.5)) | (t >= 0.7)

    calls = []
    found = _bisect(lambda t: calls.append(np.size(t)) or beyond(t), t_in, t_out, tol=1e-9)
    assert abs(found - expected) <= 1e-9 and len(calls) <= 6  # 65x shrink a round: 5 rounds from 1 to 1e-9
