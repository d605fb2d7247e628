r"""Numerical inverse kinematics on Pinocchio: damped least squares inside the joint limits.

For any hand (any fixed-base tree), :class:`InverseKinematics` finds joint angles
that put frames (fingertips) at targets in the root frame: a position (3,) or a
full placement (position and rotation). It iterates Levenberg-Marquardt steps on
Pinocchio's frame Jacobians::

    e = [p - p*, l log3(R*^T R)]               (position, m; orientation, rad times l, default 0.05 m)
    J = [J_p, l Jlog3 J_w]                     (pin.getFrameJacobian rows, LOCAL_WORLD_ALIGNED)
    d = q - q_rest,  W = diag(range^2)         (q_rest: the middle of every joint's range)
    dq = -d + W J^T (J W J^T + lambda I)^-1 (J d - e),  lambda = |e|^2 + 1e-14 m^2

the step that meets the linearised task (J dq = -e) and, among such steps, comes
nearest the rest posture (weighted by the joint ranges); on a redundant digit the
solution is the posture nearest q_rest that reaches the target (locally), a smooth
function of the target, and on a square task the plain Gauss-Newton step. The
damping is Yamashita and Fukushima's (quadratic convergence where the target is
reached, even through singular postures). Each step is projected onto the joint limits:
a joint at a limit that the step pushes outward is frozen and the step re-solved
without it, so that the other joints make up for it. The limits are never left.

:meth:`InverseKinematics.track` solves a path of targets, each sample warm-started
from the previous solutions (linear extrapolation): the solution stays on one
continuous branch (the elbow of a planar chain; on a redundant digit, such as
Allegro's 4-joint fingers reaching 3-D positions, the minimal-norm increments
pick the posture). A target that is out of reach within the limits is not
clamped: its residual is returned, and the callers refuse the plan.

:func:`closest_within_limits` finds the reachable target nearest to an
unreachable one (bounded least squares, :func:`scipy.optimize.least_squares`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ._arrays import vector
from .errors import InputError
from .model import Hand

__all__ = ["ANGLE_LENGTH", "TOLERANCE", "IKSolution", "InverseKinematics", "closest_within_limits"]

ANGLE_LENGTH = 0.05
"""m: an orientation error of 1 rad weighs as much as a position error of this length (a finger's)."""
TOLERANCE = 1e-12
"""m: the weighted error norm at which a solve has converged."""
_DAMPING_FLOOR = 1e-14  # m^2: keeps J^T J + lambda I invertible at the solution of a singular posture
_MAX_ITERATIONS = 100
_ACCEPT = 1e-6  # m: an error below which a step that brings the posture nearer is taken even if the error grows
_STEP_TOL = 1e-7  # rad: the posture has converged when a null-space step moves less than this
_POLISH = 30  # the most pure task steps that end a solve
_MAX_PULL = 0.2  # rad: the largest null-space move toward the rest posture in one step


@dataclass(frozen=True)
class IKSolution:
    """One solve.

    Attributes:
        q: (nq,) joint angles, rad (m for prismatic joints), inside the limits.
        residual: The weighted error norm at q, m (orientation weighted by :data:`ANGLE_LENGTH`).
        iterations: Steps taken.
        converged: ``residual <= tol``.
    """

    q: np.ndarray
    residual: float
    iterations: int
    converged: bool


class InverseKinematics:
    """Damped least squares for frames of `hand` (see the module docstring).

    Args:
        hand: The model; the solver keeps its own Pinocchio data.
        frames: The frames to place (link or joint names, e.g. ``hand.fingertip_frames.values()``).
        orientation: Per frame, whether its rotation is a target too (default: position only).
        joints: Indices (into q) of the joints that may move; default every joint of the digits that
            carry the frames' links. The others keep the guess's value.
        limits: Keep q inside the URDF's limits (default). False: unbounded (the plan as asked).
        angle_length: m per rad, the weight of the orientation error against the position error.
        margin: With `limits`, keep this far inside each limit, rad (m), and at most 1 % of the joint's
            range inside (a short prismatic joint, a narrow revolute one).

    Raises:
        InputError: An unknown frame, a bad joint index, or mismatched lengths.
    """

    def __init__(self, hand: Hand, frames: Sequence[str], orientation: Sequence[bool] | None = None, *,
                 joints: Sequence[int] | None = None, limits: bool = True,
                 angle_length: float = ANGLE_LENGTH, margin: float = 0.0) -> None:
        if not isinstance(hand, Hand):
            raise InputError("hand", f"expected a prosthand.Hand (prosthand.load_hand()), got {type(hand).__name__}")
        self.hand, self.frames = hand, list(frames)
        if not self.frames:
            raise InputError("frames", "expected at least one frame name", frames)
        self._ids = [hand.frame_id(f) for f in self.frames]
        orientation = [False] * len(self.frames) if orientation is None else [bool(o) for o in orientation]
        if len(orientation) != len(self.frames):
            raise InputError("orientation", f"expected one flag per frame ({len(self.frames)}), got "
                             f"{len(orientation)}", orientation)
        self.orientation = orientation
        if joints is None:
            joints = sorted({i for k in self._ids for i in _supporting(hand, k)})
        self.joints = np.array([hand._joint_index(i) for i in joints], dtype=int)
        self.limits = bool(limits)
        self.angle_length = float(angle_length)
        # the rest posture (middle of the ranges) and the squared ranges, which weigh the null-space steps
        self._rest = 0.5 * (hand.lower + hand.upper)[self.joints]
        unbounded = np.full(self.joints.size, np.inf)
        margin = np.minimum(float(margin), 0.01 * (hand.upper - hand.lower)[self.joints])  # per joint: <= 1 % of its range
        self.margin_used = float(np.max(margin, initial=0.0)) if limits else 0.0
        self._lower = np.minimum(hand.lower[self.joints] + margin, self._rest) if limits else -unbounded
        self._upper = np.maximum(hand.upper[self.joints] - margin, self._rest) if limits else unbounded
        self._spread = np.maximum((hand.upper - hand.lower)[self.joints], 1e-3) ** 2
        self._data = hand.model.createData()
        self.rows = sum(6 if o else 3 for o in orientation)

    # one state -------------------------------------------------------------------------------------
    def error(self, q: np.ndarray, positions: np.ndarray,
              rotations: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """The weighted error e (rows,) and its Jacobian (rows, len(joints)) at q (nq,), m and m/rad.

        Args:
            q: (nq,) joint angles. positions: (k, 3) targets, m. rotations: (k, 3, 3) or None.
        """
        model, data = self.hand.model, self._data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        e, jac = np.empty(self.rows), np.empty((self.rows, self.joints.size))
        r = 0
        for k, fid in enumerate(self._ids):
            placement = data.oMf[fid]
            j_world = _frame_jacobian(model, data, fid)[:, self.joints]
            e[r:r + 3] = placement.translation - positions[k]
            jac[r:r + 3] = j_world[:3]
            r += 3
            if self.orientation[k]:
                relative = rotations[k].T @ placement.rotation  # R*^T R
                e[r:r + 3] = self.angle_length * pin.log3(relative)
                # d/dt log3(R*^T R) = Jlog3 w_local, w_local = R^T w_world
                jac[r:r + 3] = self.angle_length * pin.Jlog3(relative) @ placement.rotation.T @ j_world[3:]
                r += 3
        return e, jac

    def jacobian(self, q) -> np.ndarray:
        """(rows, len(joints)) the unweighted task Jacobian at q (nq,): position rows d p / d q (m/rad), and
        angular rows (world axes, 1) for frames with an orientation target."""
        q = vector("q", q, self.hand.nq)
        model, data = self.hand.model, self._data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        blocks = []
        for k, fid in enumerate(self._ids):
            j = _frame_jacobian(model, data, fid)[:, self.joints]
            blocks.append(j if self.orientation[k] else j[:3])
        return np.vstack(blocks)

    def solve(self, positions, rotations=None, guess=None, *, tol: float = TOLERANCE,
              max_iterations: int = _MAX_ITERATIONS) -> IKSolution:
        """Joint angles putting each frame at its target.

        Args:
            positions: (k, 3) target positions in the root frame, m (one per frame).
            rotations: (k, 3, 3) target rotations (used for frames with ``orientation``), or None.
            guess: (nq,) start inside the limits (moved onto the margin where it is nearer a limit), default
                ``hand.neutral()`` clipped to the limits.
            tol: Converged when the weighted error norm is at most this, m.

        Raises:
            InputError: Bad shapes, non-finite targets, or a guess outside the limits.
        """
        positions, rotations = self._targets(positions, rotations)
        q = self._guess(guess)
        return self._solve(q, positions, rotations, tol, max_iterations)

    def _targets(self, positions, rotations) -> tuple[np.ndarray, np.ndarray | None]:
        k = len(self.frames)
        positions = np.asarray(positions, dtype=float)
        if positions.shape != (k, 3) or not np.all(np.isfinite(positions)):
            raise InputError("positions", f"expected ({k}, 3) finite positions (m), got shape {positions.shape}")
        if any(self.orientation):
            rotations = np.asarray(rotations, dtype=float) if rotations is not None else None
            if rotations is None or rotations.shape != (k, 3, 3) or not np.all(np.isfinite(rotations)):
                raise InputError("rotations", f"expected ({k}, 3, 3) rotation matrices for the orientation "
                                 "targets", rotations)
        return positions, rotations

    def _clipped(self, q: np.ndarray) -> np.ndarray:
        out = q.copy()
        out[self.joints] = np.clip(q[self.joints], self._lower, self._upper)
        return out

    def _guess(self, guess) -> np.ndarray:
        if guess is None:
            return self._clipped(self.hand.neutral())
        q = vector("guess", guess, self.hand.nq).copy()
        sub = q[self.joints]
        if self.limits and (np.any(sub < self.hand.lower[self.joints]) or np.any(sub > self.hand.upper[self.joints])):
            raise InputError("guess", "expected a configuration inside the joint limits", guess)
        return self._clipped(q)  # a start inside the limits but within the margin of one: moved onto the margin

    def _solve(self, q: np.ndarray, positions: np.ndarray, rotations: np.ndarray | None, tol: float,
               max_iterations: int) -> IKSolution:
        """Damped steps toward the target and toward the rest posture in the task's null space.

        A step is taken when it reduces the error, or when it brings the posture nearer while the
        error stays below _ACCEPT; it stops when the error is below `tol` and a step moves less than
        _STEP_TOL. The last steps are pure task steps (pull 0), so that the error ends below `tol`.
        """
        q = q.copy()
        e, jac = self.error(q, positions, rotations)
        cost, distance = float(e @ e), self._distance(q)
        iterations, boost = 0, 1.0  # boost grows while steps fail
        while iterations < max_iterations:
            iterations += 1
            trial = self._step(q, e, jac, boost * (cost + _DAMPING_FLOOR), 1.0 / boost)
            if trial is None:
                break  # every moving joint sits at a limit the error pushes it against
            e_new, jac_new = self.error(trial, positions, rotations)
            cost_new, distance_new = float(e_new @ e_new), self._distance(trial)
            if cost_new < cost or (cost_new <= _ACCEPT * _ACCEPT and distance_new < distance):
                moved = float(np.max(np.abs(trial - q)))
                q, e, jac, cost, distance = trial, e_new, jac_new, cost_new, distance_new
                boost = max(boost / 10.0, 1.0)
                if cost <= tol * tol and moved <= _STEP_TOL:
                    break
            else:
                boost *= 10.0
                if boost > 1e12:
                    break  # a local minimum: out of reach (or the limits hold it), or the posture is optimal
        for _ in range(_POLISH):  # back onto the target, without posture steps
            if cost <= tol * tol:
                break
            iterations += 1
            trial = self._step(q, e, jac, cost + _DAMPING_FLOOR, 0.0)
            if trial is None:
                break
            e_new, jac_new = self.error(trial, positions, rotations)
            if float(e_new @ e_new) >= cost:
                break
            q, e, jac, cost = trial, e_new, jac_new, float(e_new @ e_new)
        residual = float(np.sqrt(cost))
        return IKSolution(q, residual, iterations, residual <= tol)

    def _distance(self, q: np.ndarray) -> float:
        d = q[self.joints] - self._rest
        return float(d @ (d / self._spread))

    def _step(self, q: np.ndarray, e: np.ndarray, jac: np.ndarray, damping: float,
              pull: float) -> np.ndarray | None:
        """q after one damped step toward the target and, in the task's null space, a fraction `pull` of the
        way toward the rest posture (at most _MAX_PULL rad); projected on the limits (joints pushed outward
        at a limit frozen, the step re-solved)."""
        sub = q[self.joints]
        offset = sub - self._rest
        free = np.ones(self.joints.size, dtype=bool)
        for _ in range(self.joints.size + 1):
            if not free.any():
                return None
            j, w = jac[:, free], self._spread[free]
            a = (j * w) @ j.T + damping * np.eye(j.shape[0])
            solved = np.linalg.solve(a, np.column_stack([e, j @ offset[free]]))
            toward = w * (j.T @ solved[:, 1]) - offset[free]  # the null-space move onto the rest posture
            if pull > 0:
                toward *= min(pull, _MAX_PULL / max(float(np.max(np.abs(toward))), 1e-300))
            dq = np.zeros(self.joints.size)
            dq[free] = -w * (j.T @ solved[:, 0]) + (toward if pull > 0 else 0.0)
            blocked = free & (((sub <= self._lower) & (dq < 0)) | ((sub >= self._upper) & (dq > 0)))
            if not blocked.any():
                break
            free &= ~blocked
        out = q.copy()
        out[self.joints] = np.clip(sub + dq, self._lower, self._upper)
        return out

    # paths ---------------------------------------------------------------------------------------------
    def track(self, positions, rotations=None, start=None, *, tol: float = TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
        """Solve a path of targets, each sample warm-started from the previous ones (one continuous branch).

        Args:
            positions: (N, k, 3) target positions along the path, m.
            rotations: (N, k, 3, 3) target rotations, or None (position-only frames).
            start: (nq,) the guess of the first sample (inside the limits).

        Returns:
            (N, nq) joint angles and (N,) residuals, m (see :class:`IKSolution`).

        A change of branch between two samples (the IK of a sample converging onto another posture family,
        e.g. where the path crosses a singular posture) is not detected here: the plans built on it
        (:mod:`prosthand.fingertips`) check their spline between the samples against the targets and refuse it.
        """
        positions = np.asarray(positions, dtype=float)
        n = positions.shape[0] if positions.ndim == 3 else -1
        if n < 1:
            raise InputError("positions", f"expected (N, {len(self.frames)}, 3) positions, got shape {positions.shape}")
        q = self._guess(start)
        qs, residuals = np.empty((n, self.hand.nq)), np.empty(n)
        for i in range(n):
            guess = q if i < 2 else self._clipped(2 * qs[i - 1] - qs[i - 2])
            p, r = self._targets(positions[i], None if rotations is None else rotations[i])
            # the first sample may start far from the rest posture: let its null-space steps converge
            solution = self._solve(guess if i >= 2 else q, p, r, tol, _MAX_ITERATIONS if i else 20 * _MAX_ITERATIONS)
            if i >= 2 and not solution.converged:  # the extrapolation overshot: restart from the last sample
                retry = self._solve(qs[i - 1], p, r, tol, _MAX_ITERATIONS)
                solution = retry if retry.residual < solution.residual else solution
            qs[i], residuals[i] = solution.q, solution.residual
            q = solution.q
        return qs, residuals


def _frame_jacobian(model: pin.Model, data: pin.Data, frame_id: int) -> np.ndarray:
    """(6, nv) the frame's Jacobian, LOCAL_WORLD_ALIGNED (eigenpy returns a (6,) vector when nv = 1)."""
    return np.reshape(pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED), (6, model.nv))


def _supporting(hand: Hand, frame_id: int) -> list[int]:
    """Indices into q of the joints between the root and a frame."""
    out, joint = [], hand.model.frames[frame_id].parentJoint
    while joint > 0:
        out.append(hand.model.joints[joint].idx_q)
        joint = hand.model.parents[joint]
    return out


def closest_within_limits(solver: InverseKinematics, positions, rotations=None, guess=None) -> IKSolution:
    """The joint angles inside the limits whose frames come nearest the targets (weighted least squares).

    A bounded least-squares problem (scipy's trust-region reflective method) on the error of
    :meth:`InverseKinematics.error`, started from `guess`; where the target is reachable it is
    the IK solution, elsewhere the nearest reachable placement (position and orientation
    weighted as in the module docstring). The result is refined by :meth:`InverseKinematics.solve`.

    Returns:
        The :class:`IKSolution` (``converged`` False where the target is out of reach).
    """
    positions, rotations = solver._targets(positions, rotations)
    q = solver._guess(guess)
    base = q.copy()
    lo, hi = solver._lower, solver._upper

    def full(x: np.ndarray) -> np.ndarray:
        out = base.copy()
        out[solver.joints] = x
        return out

    from scipy.optimize import least_squares  # here: scipy costs every command ~0.8 s of start-up

    fit = least_squares(lambda x: solver.error(full(x), positions, rotations)[0], q[solver.joints],
                        jac=lambda x: solver.error(full(x), positions, rotations)[1], bounds=(lo, hi),
                        method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    start = full(np.clip(fit.x, lo, hi))
    return solver._solve(start, positions, rotations, TOLERANCE, _MAX_ITERATIONS)
