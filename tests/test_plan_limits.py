"""The limit-respecting variant of the paper's plan: inside the limits, end points as near the paper's as they allow."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prosthand import kinematics as kin
from prosthand.config import from_dict
from prosthand.experiment import build_plan
from prosthand.fingertips import within_limits
from prosthand.planning import PAPER, paper_plan


@pytest.fixture(scope="module")
def respected(hand):
    return within_limits(hand, PAPER)


def test_the_papers_plan_leaves_the_limits_and_the_variant_does_not(hand, respected):
    assert {v.joint for v in paper_plan(hand).limit_report(hand)} == {"little_dip"}
    plan = paper_plan(hand, limits="respect")
    assert plan.limit_report(hand, samples=20001) == []
    scenario, moved = respected
    assert set(moved) == {"little"}
    assert {k: v for k, v in scenario.digits.items() if k != "little"} == {k: v for k, v in PAPER.digits.items()
                                                                        if k != "little"}


def _nearest_phi_inside(hand, chain, point, phi_paper):
    """Independent oracle: scan the orientation at the fixed tip point, closed-form IK, keep postures inside."""
    phis = phi_paper + np.radians(np.linspace(-20.0, 20.0, 400001))  # 1e-4 deg steps
    q = kin.inverse(chain, np.column_stack([np.full_like(phis, point[0]), np.full_like(phis, point[1]), phis]))
    cols = list(chain.joint_indices)
    inside = np.all((q >= hand.lower[cols]) & (q <= hand.upper[cols]), axis=1)
    return phis[inside][np.argmin(np.abs(phis[inside] - phi_paper))]


def test_the_end_points_are_as_near_the_papers_as_the_limits_allow(hand, respected):
    scenario, moved = respected
    chain = paper_plan(hand).chains["little"]
    paper, new = PAPER.digits["little"], scenario.digits["little"]
    for key in ("start", "end"):
        distance_mm = 1e3 * math.dist(getattr(paper, key), getattr(new, key))
        assert distance_mm < 1e-6 and moved["little"][f"{key}_mm"] == pytest.approx(distance_mm, abs=1e-9)
        phi_paper, phi_new = getattr(paper, f"phi_{key}"), getattr(new, f"phi_{key}")
        oracle = _nearest_phi_inside(hand, chain, getattr(paper, key), phi_paper)
        assert abs(phi_new - oracle) < math.radians(2e-4)
        assert moved["little"][f"phi_{key}_deg"] == pytest.approx(math.degrees(phi_new - phi_paper), abs=1e-9)


def test_limits_respect_from_config_and_numerical_ik(hand):
    plan, kind = build_plan(hand, from_dict({"plan": {"limits": "respect"}}))
    assert kind == "paper" and plan.limit_report(hand) == []
    numerical, _ = build_plan(hand, from_dict({"plan": {"limits": "respect", "ik": "numerical"}}))
    t = np.linspace(0.0, 20.0, 801)
    np.testing.assert_allclose(numerical.sample(t)[0], plan.sample(t)[0], rtol=0, atol=1e-9)
    assert numerical.limit_report(hand) == []
