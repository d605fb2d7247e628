"""The grasp's approach plan: the paper's Figure 7 motion, its end moved so that each pad touches the rod.

The paper's final fingertips lie on the rod's faces (the fingers' at X = 0.045 m, the
thumb's at X = 0.035 m), so a fingertip pad centred on the tip frame would end half inside
the rod. :func:`grasp_plan` keeps the paper's task-space plan (Table 1, cubic in time) but
moves each digit's end point along the digit's plane until its pad's centre is one pad
radius outside the nearest face of the rod: the approach ends on the surface, and the
squeeze (:mod:`prosthand.contact.controller`) presses the pads in.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import ConfigError
from ..model import Hand
from ..planning import PAPER, PaperScenario, TaskSpacePlan, paper_plan
from ..plants import Rod

__all__ = ["GraspGeometry", "grasp_geometry", "grasp_plan"]


@dataclasses.dataclass(frozen=True)
class GraspGeometry:
    """Where each pad touches the rod at the end of the approach (the plan's, not a measurement).

    Attributes:
        normal: digit -> (3,) outward unit normal of the rod face the pad touches, hand frame.
        pad_centre: digit -> (3,) the pad's centre at the end of the approach, m.
    """

    normal: dict[str, np.ndarray]
    pad_centre: dict[str, np.ndarray]


def _nearest_face(rod: Rod, point: np.ndarray) -> tuple[np.ndarray, float]:
    """(outward normal, signed distance of `point` from that face's plane) of the rod face nearest `point`."""
    rel = point - np.asarray(rod.centre)
    half = 0.5 * np.asarray(rod.size)
    axis = int(np.argmax(np.abs(rel) - half))  # the face the point is farthest outside of (or least inside)
    normal = np.zeros(3)
    normal[axis] = 1.0 if rel[axis] >= 0 else -1.0
    return normal, float(abs(rel[axis]) - half[axis])


def grasp_geometry(hand: Hand, rod: Rod, pad_radius: float, scenario: PaperScenario = PAPER) -> tuple[
        PaperScenario, GraspGeometry]:
    """The scenario whose end points put every pad on the rod's surface, and the contact normals.

    Args:
        hand: The hand (the paper's digits). rod: The object. pad_radius: The pads' radius, m.
        scenario: The task-space scenario to move the end points of (default the paper's).

    Raises:
        ConfigError: A digit's end point cannot be moved onto the face (its plane is parallel to the face).
    """
    final = paper_plan(hand, scenario).sample(scenario.tf)[0][0]
    tips = hand.fingertip_positions(final)
    digits, normals, centres = {}, {}, {}
    for name, target in scenario.digits.items():
        mcp = hand.model.getJointId(hand.joint_names[hand.digits[name][0]])
        rotation = np.asarray(hand.model.jointPlacements[mcp].rotation)
        plane = rotation[:, :2]  # the digit's plane axes (task X, Y) in the hand frame
        normal, distance = _nearest_face(rod, tips[name])
        along = plane.T @ normal
        if np.linalg.norm(along) < 1e-6:
            raise ConfigError(f"plan.{name}", f"digit '{name}' moves in a plane parallel to the rod face it ends on")
        shift = (pad_radius - distance) * along / (along @ along)  # in-plane shift: the pad centre r outside
        end = tuple(float(x) for x in np.asarray(target.end) + shift)
        digits[name] = dataclasses.replace(target, end=end)
        normals[name] = normal
        centres[name] = tips[name] + plane @ shift
    return PaperScenario(scenario.t0, scenario.tf, digits), GraspGeometry(normals, centres)


def grasp_plan(hand: Hand, rod: Rod, pad_radius: float, approach_time: float) -> tuple[TaskSpacePlan, GraspGeometry]:
    """The approach: the paper's task-space plan over [0, `approach_time`] s, ending with every pad on the rod.

    Returns:
        (plan, geometry): the joint plan (it holds its end after ``approach_time``) and the contact normals.
    """
    scenario = dataclasses.replace(PAPER, tf=float(approach_time))
    moved, geometry = grasp_geometry(hand, rod, pad_radius, scenario)
    return paper_plan(hand, moved), geometry
