"""The grasp controller: the paper's adaptive law, a squeeze inside the friction cone, and an object estimate.

    tau = Y(q, q_dot, qr_dot, qr_ddot) pi_hat + K_D r          the paper's law (eqs. 34-39)
        + K_P e                                                 a joint stiffness for the hold
        + sigma F_s sum_i J_i(q)^T d_i                          the squeeze (an internal force)
        + m_hat w(q),  w(q) = sum_i s_i J_i(q)^T (-g)           the held object's weight, estimated

with J_i the (3, nv) linear Jacobian of digit i's fingertip in the hand frame, d_i the unit
direction into the rod face its pad touches at the end of the approach (from the plan's
geometry, never measured) scaled so that the squeeze forces cancel (thumb 1, each finger
1/4: sum_i d_i = 0), s_i the weight's share per digit (thumb 1/2, each finger 1/8), g the
gravity vector. The controller measures only joint angles and speeds, and binary contact
per fingertip pad (touching or not); it is never told the object's mass or any force.

Adaptation (the argument and its numbers are in the README, "Grasping with contact"):

- the hand's estimate pi_hat follows the paper's law, dpi_hat/dt = Gamma^-1 Y^T r, in free motion,
  and each digit's parameters freeze from the moment its pad first touches: a blocked finger has an
  error the law would otherwise integrate without bound (the freeze latches: a digit dragged away by a
  falling object must not adapt on that transient either);
- the object's weight is the one new unknown, estimated at the object level through the
  grasp map: dm_hat/dt = gamma_m w(q)^T r while every pad touches (a Slotine-Li law for one
  parameter whose regressor is w; it acts only along the weight's direction, where the
  object is free to move once its support is gone);
- the squeeze level sigma rises from 0 to 1 over ``ramp_time`` s once every pad touches, and falls
  to 0 within :data:`RELEASE_TIME` once a pad loses its contact (the object is slipping away).

The internal state is [pi_hat (n), m_hat, sigma].
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..control import AdaptiveController, Controller
from ..errors import ConfigError
from ..model import Hand

__all__ = ["GraspController", "SHARES", "RELEASE_TIME"]

SHARES = {"thumb": (1.0, 0.5), "finger": (0.25, 0.125)}
RELEASE_TIME = 0.02
"""s: the squeeze falls from full to zero this fast once a pad loses contact (unopposed, a full squeeze
would throw the light digits at each other: measured, a blow-up at 1e4 rad/s within 0.1 s of a drop)."""
"""(squeeze share, weight share) of the thumb and of each of the four fingers."""


class GraspController(Controller):
    """See the module docstring.

    Args:
        hand: The model whose structure the law uses (its regressor and Jacobians; never its masses).
        law: The paper's adaptive law on `hand`.
        directions: digit -> (3,) unit vector into the rod at its pad (the plan's face normals, inward).
        squeeze: F_s, N: the thumb's normal force (each finger takes a quarter).
        gamma_mass: gamma_m, kg^2 / (N m rad): the object estimate's adaptation rate (0: no estimate).
        stiffness: (nv,) or a number: K_P, N m/rad.
        ramp_time: s, the squeeze's rise time once every pad touches.
    """

    name = "grasp"

    def __init__(self, hand: Hand, law: AdaptiveController, directions: dict[str, np.ndarray], *,
                 squeeze: float, gamma_mass: float, ramp_time: float, stiffness) -> None:
        if set(directions) != set(hand.digits):
            raise ConfigError("grasp", f"expected a squeeze direction for each digit ({', '.join(hand.digits)})")
        self.hand, self.law, self.nv = hand, law, hand.nv
        self.squeeze, self.gamma_mass, self.ramp_time = float(squeeze), float(gamma_mass), float(ramp_time)
        self.state_names = list(law.state_names) + ["object_mass_estimate", "squeeze_level"]
        self._n = len(law.state_names)
        self._model, self._data = hand.model, hand.model.createData()
        self._frames = [hand.frame_id(hand.fingertip_frames[d]) for d in hand.digits]
        squeeze_share = np.array([SHARES["thumb" if d == "thumb" else "finger"][0] for d in hand.digits])
        weight_share = np.array([SHARES["thumb" if d == "thumb" else "finger"][1] for d in hand.digits])
        # (3 n_digits,) stacked like the Jacobians: tau = dirs @ J is sum_i J_i^T (share_i d_i)
        self._squeeze_dirs = (squeeze_share[:, None] * np.array([directions[d] for d in hand.digits])).ravel()
        self._weight_dirs = (weight_share[:, None] * (-hand.gravity_vector)[None, :]).ravel()
        self._Lambda = law.gains.Lambda
        self.stiffness = np.broadcast_to(np.asarray(stiffness, dtype=float), (self.nv,)).copy()
        # which digit each estimated parameter belongs to (the regressor is block-diagonal by digit)
        probe = hand.random_configuration(np.random.default_rng(0))
        y = np.abs(law.dynamics.tracking_regressor(probe, np.ones(self.nv), np.ones(self.nv), np.ones(self.nv)))
        digit_of_joint = np.empty(self.nv, dtype=int)
        for k, idx in enumerate(hand.digits.values()):
            digit_of_joint[list(idx)] = k
        self._param_digit = digit_of_joint[np.argmax(y, axis=0)]
        self.contacts = np.zeros(len(hand.digits), dtype=bool)
        self.touched = np.zeros(len(hand.digits), dtype=bool)  # has touched since the start (latches)
        self._all_touch, self._any_touched = False, False
        self._adapting = np.ones(self._n)  # 1 for the estimates that still adapt, 0 for the frozen ones

    def sense_contacts(self, touching: np.ndarray) -> None:
        """The binary contact sensors: (n_digits,) bool, True where the digit's pad touches something."""
        self.contacts = np.asarray(touching, dtype=bool)
        self._all_touch = bool(self.contacts.all())
        if not self.touched[self.contacts].all():  # a first touch: that digit's estimate freezes from now on
            self.touched |= self.contacts
            self._any_touched = True
            self._adapting = (~self.touched[self._param_digit]).astype(float)

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.law.initial_state(), [0.0, 0.0]])

    def _jacobians(self, q: np.ndarray) -> np.ndarray:
        """(3 n_digits, nv) the fingertips' linear Jacobians in the hand frame, stacked digit by digit."""
        model, data = self._model, self._data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        return np.vstack([pin.getFrameJacobian(model, data, f, frame)[:3] for f in self._frames])

    def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
        n = self._n
        tau, pi_dot = self.law.output(t, q, v, q_desired, q_dot_desired, q_ddot_desired, state[:n])
        tau = tau + self.stiffness * (q_desired - q)
        m_hat, sigma = state[n], state[n + 1]
        out_dot = np.zeros(n + 2)
        out_dot[:n] = pi_dot
        if self._any_touched:
            out_dot[:n] *= self._adapting
        all_touch = self._all_touch
        if all_touch or sigma > 0 or m_hat != 0:
            jac = self._jacobians(q)
            w = self._weight_dirs @ jac
            tau = tau + (min(max(sigma, 0.0), 1.0) * self.squeeze) * (self._squeeze_dirs @ jac) + m_hat * w
            if all_touch:
                r = (q_dot_desired - v) + self._Lambda * (q_desired - q)
                out_dot[n] = self.gamma_mass * (w @ r)
                out_dot[n + 1] = 1.0 / self.ramp_time if sigma < 1.0 else 0.0
            elif sigma > 0.0:  # a pad lost its contact (the object slips away): stop squeezing, fast
                out_dot[n + 1] = -1.0 / RELEASE_TIME
        return tau, out_dot
