"""The closed-form model against Pinocchio, and the printed paper's errata, measured.

:func:`run_crosscheck` draws seeded random states of every digit and compares, per
digit and quantity, the closed form (:mod:`prosthand.dynamics`,
:mod:`prosthand.kinematics`, :mod:`prosthand.planning`) with an independent
reference: Pinocchio for M, C, c = C v, G, the Slotine-Li regressor times the base
parameters, the base map, fingertip placements and frame Jacobians; round trips
for inverse kinematics (IK(FK) leaves out the samples within 1e-3 rad of a
singular posture, where the tip does not determine the angles); finite differences
for the planned joint velocities and accelerations. It also evaluates the
printed Appendix A (:mod:`prosthand.dynamics.printed`) on every digit of matching
structure, to confirm each erratum numerically: the printed form disagrees with
Pinocchio, the corrected one agrees.

Sampling (seeded, ``numpy.random.default_rng(seed)``): joint angles uniform within
the joint limits (over [-pi, pi] for a joint whose limits are equal), velocities v,
vr uniform in +-3 rad/s, accelerations a, ar uniform in +-30 rad/s^2.

Errors: per digit and quantity, ``max_abs_err`` is the largest absolute difference
over all samples and entries, and ``max_rel_err = max_abs_err / max |reference|``
over the same samples and entries (0 when both are 0). Dividing by the largest
reference entry rather than entry by entry keeps near-zero entries (an off-diagonal
C at a small velocity, G near a horizontal link) from inflating the error; it reads
as "error in units of the quantity's scale". The base map is compared per
parameter, since its entries mix kg m^2 and kg m. A check passes at
``max_rel_err <= TOLERANCE`` (1e-10).

A quantity can be zero by structure (C and C v of a one-joint digit, G of a digit whose
plane is horizontal, a first moment of a centre of mass on the joint axis), and then
the reference is round-off (7e-21 N m s/rad) and the closed form an exact 0. So the
largest reference magnitude is floored at :data:`ZERO_FLOOR` (1e-3) times the
quantity's natural scale on the digit, from its moving mass m (kg), its reach L (the
sum of its link lengths, m), the in-plane gravity |g| and the sampling bounds V, A:
m L^2 for M and the ZZ parameters, m L^2 V for C, m L^2 V^2 for C v,
m L (L A + |g|) for the torques (G, Y pi_b, Appendix A), m L for the first moments,
L for fingertip positions (plus the digit's base offset) and J, L V for J dot, 1 for
rotations and angles, and 1 rad over the plan's duration (squared) for its rates (the
whole-hand checks take the largest digit's scale). On real hands every reference is
above a few per cent of its scale, so the floor changes nothing there; a structural
zero's round-off (about 1e-16 of the scale) reads as about 1e-13. (A digit of zero
reach has no floor.)

An erratum is confirmed when, on every digit it applies to, the printed form's
relative error exceeds :data:`PRINTED_MIN` (1e-6, far above round-off) and the
corrected form's is within :data:`TOLERANCE`. If the printed and the correct term
coincide on the hand's own numbers (erratum D1 when m1 = m2, as on the paper's
hand, whose first two links are equal), the erratum is measured on a copy of the
hand whose link k has all ten standard parameters scaled by 1 + 0.25 (k - 1) (same
centres of mass, still physical), and its ``term`` says so.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import kinematics as kin
from .dynamics import base_parameters as bp
from .dynamics import closed_form as cf
from .dynamics import printed
from .dynamics.chain import PlanarChain, planar_chains
from .errors import InputError, WorkspaceError
from .model import Hand
from .planning import PAPER, DigitTarget, PaperScenario, TaskSpacePlan

__all__ = ["TOLERANCE", "PRINTED_MIN", "ZERO_FLOOR", "DEFAULT_SEED", "Check", "Erratum", "CrosscheckReport",
           "run_crosscheck"]

TOLERANCE = 1e-10  # relative: a corrected quantity further from its reference fails
ZERO_FLOOR = 1e-3  # of a quantity's natural scale: a smaller reference counts as zero (module docstring)
PRINTED_MIN = 1e-6  # relative: a printed form further than this from Pinocchio is wrong
DEFAULT_SEED = 20110505
SAMPLE_VELOCITY = 3.0  # rad/s
SAMPLE_ACCELERATION = 30.0  # rad/s^2
_DISTINCT_STEP = 0.25  # link k's parameters scaled by 1 + 0.25 (k - 1) on the distinct-mass copy


@dataclass(frozen=True)
class Check:
    """One quantity of one digit against its reference.

    Attributes:
        digit: The digit (or ``"hand"`` for whole-hand checks).
        quantity: What is compared, e.g. ``"M"``, ``"Y pi_b"``, ``"FK position"``.
        reference: What it is compared with, e.g. ``"pinocchio"``, ``"finite differences"``.
        unit: The unit of ``max_abs_err``.
        max_abs_err: Largest absolute difference.
        max_rel_err: ``max_abs_err`` over the largest reference magnitude (module docstring).
        passed: ``max_rel_err <= TOLERANCE``.
    """

    digit: str
    quantity: str
    reference: str
    unit: str
    max_abs_err: float
    max_rel_err: float
    passed: bool

    def to_dict(self) -> dict:
        """The issue's JSON entry."""
        return {"digit": self.digit, "quantity": self.quantity, "max_abs_err": self.max_abs_err,
                "max_rel_err": self.max_rel_err, "passed": self.passed}


@dataclass(frozen=True)
class Erratum:
    """One erratum of the printed paper, measured.

    Attributes:
        id, equation, term, printed, correct: As in :data:`prosthand.dynamics.printed.ERRATA`
            (``term`` notes when the distinct-mass copy was used).
        max_abs_torque_err_Nm: Largest torque error of the printed form against Pinocchio, N m
            (``None`` for a kinematic erratum).
        confirmed: The printed form disagrees and the corrected one agrees, on every digit.
        max_abs_err: Largest error of the printed form in ``unit`` (N m, or m for K1).
        corrected_max_abs_err: The same for the corrected form.
        printed_rel_err, corrected_rel_err: Relative errors (module docstring).
        unit: ``"N m"`` or ``"m"``.
        digits: The digits it was measured on.
    """

    id: str
    equation: str
    term: str
    printed: str
    correct: str
    max_abs_torque_err_Nm: float | None
    confirmed: bool
    max_abs_err: float
    corrected_max_abs_err: float
    printed_rel_err: float
    corrected_rel_err: float
    unit: str
    digits: tuple[str, ...]

    def to_dict(self) -> dict:
        """The issue's JSON entry."""
        return {"id": self.id, "equation": self.equation, "term": self.term, "printed": self.printed,
                "correct": self.correct, "max_abs_torque_err_Nm": self.max_abs_torque_err_Nm,
                "confirmed": self.confirmed}


@dataclass(frozen=True)
class CrosscheckReport:
    """The result of :func:`run_crosscheck`.

    Attributes:
        urdf: The hand's URDF. samples: States per digit. seed: The seed.
        checks: Every :class:`Check`. errata: Every applicable :class:`Erratum`.
        wall_time_s: How long the cross-check took, s.
    """

    urdf: str
    samples: int
    seed: int
    checks: tuple[Check, ...]
    errata: tuple[Erratum, ...]
    wall_time_s: float = field(default=0.0, compare=False)

    @property
    def passed(self) -> bool:
        """Every check passed (errata are findings about the paper, not failures of the model)."""
        return all(c.passed for c in self.checks)

    def to_dict(self) -> dict:
        """``{"samples", "checks": [...], "errata": [...]}``, the issue's JSON shape."""
        return {"samples": self.samples, "checks": [c.to_dict() for c in self.checks],
                "errata": [e.to_dict() for e in self.errata]}

    def to_json(self, indent: int | None = 2) -> str:
        """:meth:`to_dict` as JSON text."""
        return json.dumps(self.to_dict(), indent=indent)

    def table(self) -> str:
        """The checks and the errata as text tables for people."""
        lines = [f"{self.urdf}", f"{self.samples} seeded random states per digit (seed {self.seed}); "
                 f"pass: max rel err <= {TOLERANCE:.0e}", "",
                 f"{'digit':<8}{'quantity':<24}{'reference':<26}{'max abs err':>12}  {'unit':<12}"
                 f"{'max rel err':>12}  ok"]
        for c in self.checks:
            lines.append(f"{c.digit:<8}{c.quantity:<24}{c.reference:<26}{c.max_abs_err:>12.2e}  {c.unit:<12}"
                         f"{c.max_rel_err:>12.2e}  {'yes' if c.passed else 'NO'}")
        if self.errata:
            lines += ["", "Errata of the printed paper (reference: Pinocchio; printed vs corrected error):",
                      f"{'id':<4}{'equation':<28}{'printed error':>15}{'corrected':>12}  {'unit':<5}"
                      f"{'confirmed':<10}digits"]
            for e in self.errata:
                lines.append(f"{e.id:<4}{e.equation:<28}{e.max_abs_err:>15.3e}{e.corrected_max_abs_err:>12.1e}  "
                             f"{e.unit:<5}{'yes' if e.confirmed else 'no':<10}{', '.join(e.digits)}")
            for e in self.errata:
                lines.append(f"  {e.id}: {e.term}: printed {e.printed}; correct {e.correct}")
        failed = [c for c in self.checks if not c.passed]
        lines += ["", (f"passed: all {len(self.checks)} checks within {TOLERANCE:.0e} relative" if not failed else
                       f"FAILED: {len(failed)} of {len(self.checks)} checks beyond {TOLERANCE:.0e} relative")
                  + f" ({self.wall_time_s:.2f} s)"]
        return "\n".join(lines)


# ------------------------------------------------------------------------------------------------
# Sampling and comparison
# ------------------------------------------------------------------------------------------------

def _errors(mine: np.ndarray, reference: np.ndarray, scale: float = 0.0) -> tuple[float, float]:
    """(max abs error, relative error); the reference magnitude is floored at ZERO_FLOOR * `scale`."""
    err = float(np.max(np.abs(np.asarray(mine) - np.asarray(reference)), initial=0.0))
    size = max(float(np.max(np.abs(reference), initial=0.0)), ZERO_FLOOR * scale)
    return err, (err / size if size > 0 else (0.0 if err == 0 else math.inf))


def _check(digit: str, quantity: str, reference_name: str, unit: str, mine, reference, scale: float) -> Check:
    """`mine` against `reference`; `scale` is the quantity's natural magnitude (module docstring)."""
    err, rel = _errors(mine, reference, scale)
    return Check(digit, quantity, reference_name, unit, err, rel, bool(rel <= TOLERANCE))


@dataclass(frozen=True)
class _Scales:
    """A digit's natural magnitudes, the scales of the zero floor (module docstring)."""

    mass: float  # kg, the digit's moving mass
    reach: float  # m, the sum of its link lengths
    gravity: float  # m/s^2, in its plane

    @classmethod
    def of(cls, chain: PlanarChain) -> "_Scales":
        return cls(float(np.sum(chain.masses)), float(np.sum(chain.link_lengths)), float(np.linalg.norm(chain.gravity)))

    @property
    def inertia(self) -> float:  # kg m^2
        return self.mass * self.reach ** 2

    @property
    def moment(self) -> float:  # kg m
        return self.mass * self.reach

    @property
    def torque(self) -> float:  # N m
        return self.moment * (self.reach * SAMPLE_ACCELERATION + self.gravity)


def _sample_angles(hand: Hand, rng: np.random.Generator, n: int) -> np.ndarray:
    lower = np.where(hand.upper > hand.lower, hand.lower, -np.pi)
    upper = np.where(hand.upper > hand.lower, hand.upper, np.pi)
    return rng.uniform(lower, upper, (n, hand.nq))


@dataclass
class _States:
    q: np.ndarray
    v: np.ndarray
    vr: np.ndarray
    a: np.ndarray
    ar: np.ndarray


def _draw(hand: Hand, rng: np.random.Generator, n: int) -> _States:
    q = _sample_angles(hand, rng, n)
    v, vr = (rng.uniform(-SAMPLE_VELOCITY, SAMPLE_VELOCITY, (n, hand.nv)) for _ in range(2))
    a, ar = (rng.uniform(-SAMPLE_ACCELERATION, SAMPLE_ACCELERATION, (n, hand.nv)) for _ in range(2))
    return _States(q, v, vr, a, ar)


@dataclass
class _Reference:
    """Pinocchio's values at the sampled states (whole hand)."""

    M: np.ndarray
    C: np.ndarray
    G: np.ndarray
    f: np.ndarray  # M ar + C(q, v) vr + G, by the standard regressor


def _pinocchio(hand: Hand, s: _States) -> _Reference:
    n, nv = s.q.shape[0], hand.nv
    M, C, G, f = np.empty((n, nv, nv)), np.empty((n, nv, nv)), np.empty((n, nv)), np.empty((n, nv))
    pi = hand.parameters()
    for i in range(n):
        M[i] = hand.mass_matrix(s.q[i])
        C[i] = hand.coriolis_matrix(s.q[i], s.v[i])
        G[i] = hand.gravity(s.q[i])
        f[i] = hand.slotine_li_unchecked(s.q[i], s.v[i], s.vr[i], s.ar[i]) @ pi
    return _Reference(M, C, G, f)


def _block(x: np.ndarray, idx: list[int]) -> np.ndarray:
    return x[:, idx][:, :, idx] if x.ndim == 3 else x[:, idx]


# ------------------------------------------------------------------------------------------------
# The checks
# ------------------------------------------------------------------------------------------------

def _dynamics_checks(chain: PlanarChain, s: _States, ref: _Reference) -> list[Check]:
    idx = list(chain.joint_indices)
    q, v, vr, ar = (x[:, idx] for x in (s.q, s.v, s.vr, s.ar))
    C = cf.coriolis_matrix(chain, q, v)
    y = cf.slotine_li_regressor(chain, q, v, vr, ar)
    d, pin, scale = chain.digit, "pinocchio", _Scales.of(chain)
    return [
        _check(d, "M", pin, "kg m^2", cf.mass_matrix(chain, q), _block(ref.M, idx), scale.inertia),
        _check(d, "C (Christoffel)", pin, "N m s/rad", C, _block(ref.C, idx), scale.inertia * SAMPLE_VELOCITY),
        _check(d, "c = C v", pin, "N m", cf.coriolis_vector(chain, q, v),
               np.einsum("bij,bj->bi", _block(ref.C, idx), v), scale.inertia * SAMPLE_VELOCITY ** 2),
        _check(d, "G", pin, "N m", cf.gravity(chain, q), _block(ref.G, idx), scale.torque),
        _check(d, "Y pi_b", pin + " M ar+C vr+G", "N m", y @ cf.base_parameters(chain), _block(ref.f, idx),
               scale.torque),
    ]


def _kinematics_checks(hand: Hand, chain: PlanarChain, s: _States) -> list[Check]:
    import pinocchio as pin

    idx = list(chain.joint_indices)
    q, v = s.q[:, idx], s.v[:, idx]
    model, data = hand.model, hand.model.createData()
    fid = hand.frame_id(chain.tip_frame)  # a link's frame, also when a joint has its name
    n = q.shape[0]
    pos, rot = np.empty((n, 3)), np.empty((n, 3, 3))
    jac, jac_dot = np.empty((n, 3, chain.n)), np.empty((n, 3, chain.n))
    axes = chain.base_rotation
    for i in range(n):
        full_q, full_v = np.zeros(hand.nq), np.zeros(hand.nv)
        full_q[idx], full_v[idx] = q[i], v[i]
        pin.computeJointJacobiansTimeVariation(model, data, full_q, full_v)
        pin.updateFramePlacements(model, data)
        pos[i], rot[i] = data.oMf[fid].translation, data.oMf[fid].rotation
        # (6, nv), reshaped because Pinocchio hands a one-joint model's Jacobian back as a vector
        j6 = np.reshape(pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED), (6, -1))[:, idx]
        jd6 = np.reshape(pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED), (6, -1))[:, idx]
        jac[i] = np.vstack([(axes.T @ j6[:3])[:2], axes[:, 2] @ j6[3:]])
        jac_dot[i] = np.vstack([(axes.T @ jd6[:3])[:2], axes[:, 2] @ jd6[3:]])
    my_pos, my_rot = kin.forward_hand(chain, q)
    d, ref, reach = chain.digit, "pinocchio frame", _Scales.of(chain).reach
    checks = [_check(d, "FK position (hand)", ref, "m", my_pos, pos, reach + float(np.linalg.norm(chain.base_origin))),
              _check(d, "FK rotation (hand)", ref, "1", my_rot, rot, 1.0),
              _check(d, "J", ref + " Jacobian", "m/rad", kin.jacobian(chain, q), jac, reach),
              _check(d, "J dot", ref + " Jacobian", "m/(rad s)", kin.jacobian_dot(chain, q, v), jac_dot,
                     reach * SAMPLE_VELOCITY)]
    if chain.n in (2, 3):
        checks += _ik_checks(chain, q)
    return checks


def _task_error(chain: PlanarChain, x: np.ndarray, q: np.ndarray) -> np.ndarray:
    err = kin.forward(chain, q)[:, :x.shape[1]] - x
    if x.shape[1] == 3:
        err[:, 2] = kin.wrap(err[:, 2])
    return err


def _ik_checks(chain: PlanarChain, q: np.ndarray) -> list[Check]:
    m = kin.task_dimension(chain)
    x = kin.forward(chain, q)[:, :m]
    d, units = chain.digit, "m, rad" if m == 3 else "m"
    checks = []
    for elbow in kin.ELBOWS:
        err = _task_error(chain, x, kin.inverse(chain, x, elbow))
        checks.append(_check(d, f"FK(IK) elbow {elbow}", "target", units, x + err, x, _Scales.of(chain).reach))
    # q from x is ill-conditioned at a singular posture (error ~ eps / |sin beta|): leave out the
    # samples within 1e-3 rad of one, where the task does not determine the angles.
    psi = np.cumsum(chain.joint_signs * q, axis=1) + chain.link_offsets
    regular = np.abs(np.sin(psi[:, 1] - psi[:, 0])) > 1e-3
    q, x = q[regular], x[regular]
    branch = kin.elbow_of(chain, q)
    back = np.empty_like(q)
    for elbow in kin.ELBOWS:
        rows = branch == elbow
        if rows.any():
            back[rows] = kin.inverse(chain, x[rows], elbow)
    checks.append(_check(d, "IK(FK) both branches", "sampled q", "rad", q + kin.wrap(back - q), q, 1.0))
    return checks


# 8th-order central difference of a first derivative, on offsets -4..4 steps.
_D1 = np.array([1 / 280, -4 / 105, 1 / 5, -4 / 5, 0.0, 4 / 5, -1 / 5, 4 / 105, -1 / 280])
FD_STEP = 2.5e-3  # of the plan's duration: truncation and round-off both near 1e-13 relative


def finite_difference_rates(plan, times: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """d/dt of `plan`'s qd and of its qd' at `times`, by 8th-order central differences, (N, nq) each.

    The second is the reference for qd'' (its own reference, qd', is checked against the first).
    """
    offsets = np.arange(-4, 5) * step
    q, v, _ = plan.sample((times[:, None] + offsets[None, :]).ravel())
    q, v = q.reshape(times.size, 9, -1), v.reshape(times.size, 9, -1)
    return np.einsum("k,nkj->nj", _D1, q) / step, np.einsum("k,nkj->nj", _D1, v) / step


def _plan_checks(hand: Hand, chains: dict[str, PlanarChain], rng: np.random.Generator,
                 samples: int) -> list[Check]:
    plannable = {name: c for name, c in chains.items() if c.n in (2, 3)}
    if len(plannable) < len(chains):
        return []
    plan = _plan_for(hand, chains, rng)
    step = FD_STEP * (plan.tf - plan.t0)
    times = np.linspace(plan.t0 + 4 * step, plan.tf - 4 * step, samples)
    _, qd_dot, qd_ddot = plan.sample(times)
    fd_dot, fd_ddot = finite_difference_rates(plan, times, step)
    out, duration = [], plan.tf - plan.t0
    for name, chain in chains.items():
        idx = list(chain.joint_indices)
        out.append(_check(name, "plan qd' = J^-1 xd'", "8th-order FD of qd", "rad/s", qd_dot[:, idx],
                          fd_dot[:, idx], 1.0 / duration))
        out.append(_check(name, "plan qd''", "8th-order FD of qd'", "rad/s^2", qd_ddot[:, idx], fd_ddot[:, idx],
                          1.0 / duration ** 2))
    return out


def _plan_for(hand: Hand, chains: dict[str, PlanarChain], rng: np.random.Generator) -> TaskSpacePlan:
    """The paper's plan when the hand has the paper's digits, else a short plan per digit between
    the tips of two nearby random postures of one branch, away from singular ones."""
    if set(chains) == set(PAPER.digits):
        try:
            return TaskSpacePlan(hand, PAPER)
        except (WorkspaceError, ValueError):
            pass
    targets = {}
    for name, chain in chains.items():
        targets[name] = _random_target(hand, chain, rng)
    return TaskSpacePlan(hand, PaperScenario(0.0, 1.0, targets))


def _random_target(hand: Hand, chain: PlanarChain, rng: np.random.Generator) -> DigitTarget:
    idx = list(chain.joint_indices)
    m = kin.task_dimension(chain)
    for _ in range(200):
        q_a = _sample_angles(hand, rng, 1)[:, idx]
        q_b = q_a + rng.uniform(-0.5, 0.5, q_a.shape)
        psi = np.cumsum(chain.joint_signs * np.vstack([q_a, q_b]), axis=1) + chain.link_offsets
        beta = psi[:, 1] - psi[:, 0]
        if np.min(np.abs(np.sin(beta))) < 0.3 or np.sign(np.sin(beta[0])) != np.sign(np.sin(beta[1])):
            continue
        x_a, x_b = kin.forward(chain, q_a)[0, :m], kin.forward(chain, q_b)[0, :m]
        elbow = str(kin.elbow_of(chain, q_a)[0])
        s = np.linspace(0.0, 1.0, 201)[:, None]
        path = x_a + (x_b - x_a) * s
        try:
            q = kin.inverse(chain, path, elbow)
        except WorkspaceError:
            continue
        psi = np.cumsum(chain.joint_signs * q, axis=1) + chain.link_offsets
        if np.min(np.abs(np.sin(psi[:, 1] - psi[:, 0]))) > 0.2:  # well-conditioned all along
            phi = (float(x_a[2]), float(x_b[2])) if m == 3 else (None, None)
            return DigitTarget(start=(float(x_a[0]), float(x_a[1])), end=(float(x_b[0]), float(x_b[1])),
                               phi_start=phi[0], phi_end=phi[1], elbow=elbow)
    raise WorkspaceError(chain.digit, None, chain.reach(), f"digit '{chain.digit}': found no plannable path "
                         "between random postures for the plan check")


def _base_map_checks(hand: Hand, closed: cf.ClosedFormHand, chains: dict[str, PlanarChain], s: _States,
                     rng: np.random.Generator) -> list[Check]:
    checks = []
    pi = hand.parameters()
    scales = {name: _Scales.of(chain) for name, chain in chains.items()}
    for name, chain in chains.items():
        cols = np.concatenate([np.arange(10 * j, 10 * j + 10) for j in chain.joint_indices])
        mine = bp.base_map(chain) @ pi[cols]
        true = bp.base_parameters(chain)
        err = np.abs(mine - true)
        kinds = [p.rsplit(".", 1)[1][:2] for p in bp.base_parameter_names(chain)]  # ZZ in kg m^2, MX, MY in kg m
        floor = ZERO_FLOOR * np.array([scales[name].inertia if k == "ZZ" else scales[name].moment for k in kinds])
        size = np.maximum(np.abs(true), floor)
        rel = np.where(size > 0, err / np.where(size > 0, size, 1.0), np.where(err == 0, 0.0, math.inf))
        checks.append(Check(name, "K pi = pi_b", "closed-form pi_b", "kg m^2|kg m", float(err.max()),
                            float(rel.max()), bool(rel.max() <= TOLERANCE)))
    k_map = closed.base_map()
    n = s.q.shape[0]
    mine, ref = np.empty((n, hand.nv)), np.empty((n, hand.nv))
    for i in range(n):
        pi_random = _random_standard(chains, hand.nv, closed.lateral, rng)
        mine[i] = closed.slotine_li_unchecked(s.q[i], s.v[i], s.vr[i], s.ar[i]) @ (k_map @ pi_random)
        ref[i] = hand.slotine_li_unchecked(s.q[i], s.v[i], s.vr[i], s.ar[i]) @ pi_random
    checks.append(_check("hand", "Y_b K pi (random pi)", "pinocchio Y pi", "N m", mine, ref,
                         max(sc.torque for sc in scales.values())))
    checks.append(_check("hand", "K pi = pi_b", "ClosedFormHand", "kg m^2|kg m", k_map @ pi, closed.parameters(),
                         max(sc.moment for sc in scales.values())))
    return checks


def _random_standard(chains: dict[str, PlanarChain], nv: int, lateral: bool, rng: np.random.Generator) -> np.ndarray:
    """Random standard parameters (layout of prosthand.model.parameters) with every centre of mass
    on its link axis (anywhere in the plane if `lateral`), at any height along the joint axis."""
    pi = np.zeros(10 * nv)
    for chain in chains.values():
        for k, j in enumerate(chain.joint_indices):
            x, y, normal = chain.plane_axes[k].T
            g = chain.link_angles[k]
            along, across = math.cos(g) * x + math.sin(g) * y, -math.sin(g) * x + math.cos(g) * y
            mass = rng.uniform(0.005, 0.05)
            com = rng.uniform(0.0, 0.05) * along + rng.uniform(-0.01, 0.01) * normal
            if lateral:
                com += rng.uniform(-0.01, 0.01) * across
            a = rng.normal(size=(3, 3)) * 1e-3
            inertia = a @ a.T + 1e-7 * np.eye(3) + mass * (com @ com * np.eye(3) - np.outer(com, com))
            pi[10 * j:10 * j + 10] = [mass, *(mass * com), inertia[0, 0], inertia[0, 1], inertia[1, 1],
                                      inertia[0, 2], inertia[1, 2], inertia[2, 2]]
    return pi


def _appendix_checks(chain: PlanarChain, s: _States, ref: _Reference) -> list[Check]:
    idx = list(chain.joint_indices)
    q, v, a = s.q[:, idx], s.v[:, idx], s.a[:, idx]
    m, c, g = printed.appendix_a(chain, q, v, inertia="com", fix=("D1", "D3", "D4"))
    d, name, torque = chain.digit, "App. A fixed", _Scales.of(chain).torque
    return [_check(d, f"{name} M a", "pinocchio", "N m", np.einsum("bij,bj->bi", m, a),
                   np.einsum("bij,bj->bi", _block(ref.M, idx), a), torque),
            _check(d, f"{name} C", "pinocchio", "N m", c, np.einsum("bij,bj->bi", _block(ref.C, idx), v), torque),
            _check(d, f"{name} G", "pinocchio", "N m", g, _block(ref.G, idx), torque)]


# ------------------------------------------------------------------------------------------------
# The errata
# ------------------------------------------------------------------------------------------------

def _dynamics_erratum_errors(info, chain: PlanarChain, s: _States, ref: _Reference) -> tuple[np.ndarray, ...]:
    """(printed, corrected, reference) torques of `info`'s quantity on `chain`, (N, n) each."""
    idx = list(chain.joint_indices)
    q, v, a = s.q[:, idx], s.v[:, idx], s.a[:, idx]
    if info.quantity == "M":
        reference = np.einsum("bij,bj->bi", _block(ref.M, idx), a)
        wrong = printed.appendix_a(chain, q, v, inertia="eq40")[0]
        right = printed.appendix_a(chain, q, v, inertia="com")[0]
        return np.einsum("bij,bj->bi", wrong, a), np.einsum("bij,bj->bi", right, a), reference
    pick = 1 if info.quantity == "c" else 2
    reference = np.einsum("bij,bj->bi", _block(ref.C, idx), v) if pick == 1 else _block(ref.G, idx)
    wrong = printed.appendix_a(chain, q, v)[pick]
    right = printed.appendix_a(chain, q, v, fix=(info.id,))[pick]
    return wrong, right, reference


def _k1_errors(chain: PlanarChain, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Tip positions reached by the printed and corrected eq. (17), and the targets, in the paper's
    coordinates (relative link angles, gravity along -y), on the elbow-down branch."""
    signs, shift = printed.paper_coordinates(chain)
    qp = kin.wrap(signs * q + shift)
    qp[:, 1] = np.abs(qp[:, 1])  # elbow down

    def tip(angles: np.ndarray) -> np.ndarray:
        t = np.cumsum(angles, axis=1)
        return np.column_stack([np.sum(chain.link_lengths * np.cos(t), axis=1),
                                np.sum(chain.link_lengths * np.sin(t), axis=1)])

    target = np.column_stack([tip(qp), np.sum(qp, axis=1)])
    wrong = printed.index_inverse_kinematics_printed(chain.link_lengths, target)
    right = printed.index_inverse_kinematics_printed(chain.link_lengths, target, fix=True)
    return tip(wrong), tip(right), target[:, :2]


def _distinct_hand(hand: Hand) -> Hand:
    pi = hand.parameters().copy()
    for idx in hand.digits.values():
        for k, j in enumerate(idx):
            pi[10 * j:10 * j + 10] *= 1.0 + _DISTINCT_STEP * k
    return hand.with_parameters(pi)


def _errata(hand: Hand, chains: dict[str, PlanarChain], s: _States, ref: _Reference) -> list[Erratum]:
    distinct: list = []  # (chains, reference) of the distinct-mass copy, built on first need

    def on_distinct() -> tuple[dict[str, PlanarChain], _Reference]:
        if not distinct:
            copy = _distinct_hand(hand)
            distinct.append((planar_chains(copy), _pinocchio(copy, s)))
        return distinct[0]

    out = []
    for info in printed.ERRATA:
        names = [n for n, c in chains.items() if printed.applicable(c, info)]
        if not names:
            continue
        if info.quantity == "ik":
            results = [_k1_errors(chains[n], s.q[:, list(chains[n].joint_indices)]) for n in names]
            out.append(_measured(info, names, results, "m", info.term))
            continue
        results = [_dynamics_erratum_errors(info, chains[n], s, ref) for n in names]
        term = info.term
        if max(_errors(w, r)[1] for w, _, r in results) <= TOLERANCE:  # coincides on this hand's numbers
            copy_chains, copy_ref = on_distinct()
            results = [_dynamics_erratum_errors(info, copy_chains[n], s, copy_ref) for n in names]
            term += (f" (the printed and correct terms coincide on this hand's numbers; measured with link k's "
                     f"parameters scaled by 1 + {_DISTINCT_STEP} (k - 1))")
        out.append(_measured(info, names, results, "N m", term))
    return out


def _measured(info, names: list[str], results, unit: str, term: str) -> Erratum:
    wrong = [_errors(w, r) for w, _, r in results]
    right = [_errors(c, r) for _, c, r in results]
    confirmed = all(w[1] > PRINTED_MIN for w in wrong) and all(c[1] <= TOLERANCE for c in right)
    err = max(w[0] for w in wrong)
    return Erratum(info.id, info.equation, term, info.printed, info.correct, err if unit == "N m" else None,
                   bool(confirmed), err, max(c[0] for c in right), max(w[1] for w in wrong),
                   max(c[1] for c in right), unit, tuple(names))


# ------------------------------------------------------------------------------------------------

def run_crosscheck(hand: Hand, samples: int = 1000, seed: int = DEFAULT_SEED,
                   progress: Callable[[str], None] | None = None) -> CrosscheckReport:
    """Cross-check the closed form against Pinocchio on `hand`, and measure the printed errata.

    Args:
        hand: The loaded hand (any URDF whose digits are planar chains).
        samples: Random states per digit (>= 1).
        seed: Seed of the state generator.
        progress: Optional callback given a short message before each stage.

    Returns:
        The :class:`CrosscheckReport`.

    Raises:
        ChainError: A digit is not a planar chain (named with its joint).
        InputError: `samples` < 1.
    """
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise InputError("samples", f"expected an integer >= 1, got {samples!r}", samples)
    start = time.perf_counter()
    say = progress or (lambda message: None)
    chains = planar_chains(hand)
    closed = cf.ClosedFormHand(hand)
    rng = np.random.default_rng(seed)
    states = _draw(hand, rng, samples)
    say("pinocchio references")
    ref = _pinocchio(hand, states)
    checks: list[Check] = []
    for chain in chains.values():
        say(f"{chain.digit}: dynamics and kinematics")
        checks += _dynamics_checks(chain, states, ref)
        checks += _kinematics_checks(hand, chain, states)
        if chain.n in (2, 3) and not bp.needs_lateral(chain):
            checks += _appendix_checks(chain, states, ref)
    say("base map")
    checks += _base_map_checks(hand, closed, chains, states, rng)
    say("planned references")
    checks += _plan_checks(hand, chains, rng, samples)
    say("errata")
    errata = _errata(hand, chains, states, ref)
    order = {name: k for k, name in enumerate(list(chains) + ["hand"])}
    checks.sort(key=lambda c: order[c.digit])
    return CrosscheckReport(hand.urdf_path, samples, seed, tuple(checks), tuple(errata),
                            time.perf_counter() - start)
