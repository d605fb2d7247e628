"""The :class:`Hand`: a validated URDF in Pinocchio, with numpy dynamics queries.

All quantities are SI (rad, m, s, kg, N m); vectors follow ``Hand.joint_names``,
which is Pinocchio's joint order (depth first, children sorted by joint name:
for the default hand index, little, middle, ring, thumb). ``Hand.digits`` maps
each digit to its joint indices, so ``q[list(hand.digits["thumb"])]`` is always the
thumb's. Queries never mutate the model. Every query is thread-safe: a Hand's
``pin.Data`` is used under a lock (Pinocchio's bindings hold the GIL, so threads would not
run its algorithms in parallel anyway; for that, use processes).

The dynamics are those of rigid bodies, ``M(q) a + C(q, v) v + g(q) = tau``;
joint damping, friction and armature in the URDF are not part of them.
"""

from __future__ import annotations

import math
import operator
import os
import threading
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._arrays import vector
from ..errors import InputError, URDFError
from .meshes import check_meshes, loader_message
from .parameters import PARAMETER_NAMES, BodyConsistency, check_consistency
from .urdf import URDFDescription, read_urdf

__all__ = ["Hand", "load_hand", "default_urdf_path"]


def default_urdf_path() -> Path:
    """The embedded hand's URDF: ``prosthand/data/prosthand.urdf`` when installed,
    the repository's ``urdf/prosthand.urdf`` in a source checkout."""
    here = Path(__file__).resolve().parent.parent
    for candidate in (here / "data" / "prosthand.urdf", here.parent / "urdf" / "prosthand.urdf"):
        if candidate.is_file():
            return candidate
    raise URDFError(str(here / "data" / "prosthand.urdf"), "the embedded hand URDF is missing from the installation")


def load_hand(path: str | os.PathLike[str] | None = None, *,
              gravity: tuple[float, float, float] = (0.0, 0.0, -9.81),
              lenient_inertia: bool = False) -> "Hand":
    """Load and validate a fixed-base URDF of revolute and prismatic joints.

    Args:
        path: The URDF file; ``None`` for the embedded 14-DOF hand; a str ``"erd:NAME"`` for a
            robot that example-robot-data installs, by name (``"erd:allegro_right_hand"``, see
            :mod:`prosthand.models`: found among the installed files, never downloaded). A file
            whose name starts with ``erd:`` is given as ``"./erd:..."``.
        gravity: (3,) gravity in the root link's frame, m/s^2.
        lenient_inertia: Accept, with a :class:`~prosthand.errors.URDFWarning`, link
            inertias that break the triangle inequality (e.g. the Allegro hand's
            fingertips). Indefinite inertias and masses <= 0 are always refused.

    Returns:
        The :class:`Hand`.

    Raises:
        URDFError: The file is unreadable or not a valid model (see :mod:`prosthand.model.urdf`), or a
            mesh it names is missing, empty, too large or corrupt (see :mod:`prosthand.model.meshes`).
        InputError: `gravity` is not three finite numbers, or ``erd:NAME`` names no installed robot
            (the message lists close matches).
    """
    if isinstance(path, str) and path.startswith("erd:"):  # a shipped robot by name
        from ..models import find

        path = find(path)
    g = vector("gravity", gravity, 3)
    description = read_urdf(default_urdf_path() if path is None else path, lenient_inertia=lenient_inertia)
    check_meshes(description)
    try:
        model = pin.buildModelFromXML(description.xml)
    except Exception as exc:  # validated and rewritten above, so any refusal here is a prosthand bug
        raise URDFError(description.path, f"Pinocchio refused the model ({exc})") from None
    movable = sum(j.type in ("revolute", "prismatic") for j in description.joints.values())
    if not (model.nq == model.nv == movable == model.njoints - 1):
        raise URDFError(description.path, f"Pinocchio built nq={model.nq}, nv={model.nv} for {movable} "
                        "movable joints; expected one coordinate per joint")
    model.gravity = pin.Motion(g, np.zeros(3))
    return Hand(model, description)


_ANATOMICAL = ("thumb", "index", "middle", "ring", "little")
# A name shared by frames of several types means the first of these: a link before a joint.
_FRAME_PREFERENCE = (pin.FrameType.BODY, pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT, pin.FrameType.OP_FRAME,
                     pin.FrameType.SENSOR)
_LISTED = 8  # names listed in a message before "..."


def limit_fields(hand: "Hand") -> tuple:
    """The fields of :class:`prosthand.plots.JointLimits` for `hand` (names, lower, upper, effort, revolute), read
    without importing the plots (matplotlib): what a plot helper is sent with the result."""
    return (tuple(hand.joint_names), np.asarray(hand.lower, float), np.asarray(hand.upper, float),
            np.asarray(hand.effort, float), np.array([kind == "revolute" for kind in hand.joint_types]))


def _listing(names) -> str:
    names = list(names)
    shown = ", ".join(f"'{n}'" for n in names[:_LISTED])
    return shown + (f", ... ({len(names)} in all)" if len(names) > _LISTED else "")


def _digit_name(joint_names: list[str]) -> str:
    prefix = os.path.commonprefix(joint_names).rstrip("_-.:/ ")
    return prefix if prefix and len(joint_names) > 1 else joint_names[0]


class Hand:
    """A fixed-base hand (or any fixed-base tree) in Pinocchio.

    Build it with :func:`load_hand`. Attributes:

    * ``model`` (``pin.Model``): do not modify it; use :meth:`with_parameters`.
    * ``description``: the validated URDF (:class:`~prosthand.model.urdf.URDFDescription`).
    * ``joint_names`` (list of nq str), ``nq``, ``nv``.
    * ``body_names`` (list of nv str): the link moved by each joint.
    * ``digits``: digit name to the tuple of its joint indices (into q), root to tip.
    * ``fingertip_frames``: digit name to the name of its distal frame.
    * ``lower``, ``upper`` (nq,): position limits (rad or m); ``effort`` (N m or N),
      ``velocity`` (rad/s or m/s).
    * :meth:`geometry_model` (``"visual"`` or ``"collision"``): Pinocchio's geometry models,
      built on first use.

    Every method may be called from several threads at once (see the module docstring).
    """

    def __init__(self, model: pin.Model, description: URDFDescription) -> None:
        self.model = model
        self.description = description
        self._data = model.createData()
        self._lock = threading.Lock()  # held while self._data, _data_sl or _data_still are in use
        self._cache_lock = threading.Lock()  # held while a digit's Hand or a geometry model is built
        self._frame_ids: dict[str, int] = {}
        for frame_type in _FRAME_PREFERENCE:
            for k, frame in enumerate(model.frames):
                if frame.type == frame_type:
                    self._frame_ids.setdefault(frame.name, k)
        self.nq, self.nv = model.nq, model.nv
        self.joint_names: list[str] = [model.names[i] for i in range(1, model.njoints)]
        self.body_names: list[str] = [description.joints[n].child for n in self.joint_names]
        joints = [description.joints[n] for n in self.joint_names]
        self.lower = np.array([j.lower for j in joints])
        self.upper = np.array([j.upper for j in joints])
        self.effort = np.array([j.effort for j in joints])
        self.velocity = np.array([j.velocity for j in joints])
        self.joint_types = [j.type for j in joints]
        groups = [[i for i in range(start, model.njoints) if self._descends(i, start)]
                  for start in range(1, model.njoints) if model.parents[start] == 0]
        names = [_digit_name([model.names[i] for i in members]) for members in groups]
        if len(set(names)) < len(names):  # no distinctive prefixes: name digits by their first joint
            names = [model.names[members[0]] for members in groups]
        if set(names) <= set(_ANATOMICAL):  # show a human hand's digits thumb first
            order = sorted(range(len(names)), key=lambda k: _ANATOMICAL.index(names[k]))
            names, groups = [names[k] for k in order], [groups[k] for k in order]
        self.digits: dict[str, tuple[int, ...]] = {
            name: tuple(model.joints[i].idx_q for i in members) for name, members in zip(names, groups)}
        self._fingertip_ids = {name: self._distal_frame(members[-1]) for name, members in zip(names, groups)}
        self.fingertip_frames: dict[str, str] = {name: model.frames[k].name for name, k in self._fingertip_ids.items()}
        # The Slotine-Li regressor takes two regressor calls: one on the model, one on a copy
        # without gravity (see slotine_li_regressor), each with its own data.
        self._model_still = pin.Model(model)
        self._model_still.gravity = pin.Motion.Zero()
        self._data_sl, self._data_still = model.createData(), self._model_still.createData()
        self._zero_v = np.zeros(model.nv)
        self._digit_hands: dict[str, Hand] = {}
        self._geometry: dict[str, pin.GeometryModel] = {}
        self._lower = np.tril_indices(self.nv, -1)

    # structure ----------------------------------------------------------------------------------
    def _descends(self, joint: int, ancestor: int) -> bool:
        while joint > ancestor:
            joint = self.model.parents[joint]
        return joint == ancestor

    def _distal_frame(self, joint: int) -> int:
        """The id of the link frame on `joint`'s body farthest from the joint axis origin (the fingertip)."""
        best, best_dist = -1, -1.0
        for k, frame in enumerate(self.model.frames):
            if frame.parentJoint == joint and frame.type == pin.FrameType.BODY:
                dist = float(np.linalg.norm(frame.placement.translation))
                if dist > best_dist + 1e-15:
                    best, best_dist = k, dist
        return best  # every joint moves its child link, so there is one

    @property
    def gravity_vector(self) -> np.ndarray:
        """(3,) gravity in the root frame, m/s^2."""
        return np.array(self.model.gravity.linear)

    @property
    def urdf_path(self) -> str:
        """The URDF file this hand was read from."""
        return self.description.path

    def _joint_index(self, index: int) -> int:
        """`index` as a joint index into q; InputError for anything else (a bool, a float, out of range)."""
        try:
            k = operator.index(index) if not isinstance(index, (bool, np.bool_)) else None
        except TypeError:
            k = None
        if k is None or not 0 <= k < self.nq:
            raise InputError("index", f"{index!r} is not a joint index; expected an integer in 0..{self.nq - 1}",
                             index)
        return k

    def digit_of_joint(self, index: int) -> str:
        """The name of the digit that joint `index` (into q) belongs to.

        Raises:
            InputError: `index` is not an integer in 0..nq-1.
        """
        k = self._joint_index(index)
        return next(name for name, idx in self.digits.items() if k in idx)

    def link_lengths(self) -> dict[str, float]:
        """Body name to the distance from its joint to the next joint (or its fingertip frame), m."""
        out = {}
        for i in range(1, self.model.njoints):
            kids = [k for k in range(i + 1, self.model.njoints) if self.model.parents[k] == i]
            if kids:
                t = self.model.jointPlacements[kids[0]].translation
            else:
                t = self.model.frames[self._distal_frame(i)].placement.translation
            out[self.body_names[i - 1]] = float(np.linalg.norm(t))
        return out

    # configurations -------------------------------------------------------------------------------
    def neutral(self) -> np.ndarray:
        """(nq,) zero configuration."""
        return pin.neutral(self.model)

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """(nq,) uniform draw inside the limits (a joint with lower == upper stays there).

        Raises:
            InputError: `rng` is not a ``numpy.random.Generator``.
        """
        if not isinstance(rng, np.random.Generator):
            raise InputError("rng", f"expected a numpy.random.Generator (np.random.default_rng(seed)), got "
                             f"{type(rng).__name__}", rng)
        return rng.uniform(self.lower, self.upper)

    # dynamics -------------------------------------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia matrix M(q), (nv, nv), symmetric positive definite, kg m^2."""
        q = vector("q", q, self.nq)
        with self._lock:
            m = pin.crba(self.model, self._data, q).copy()  # Pinocchio fills the upper triangle
        m[self._lower] = m.T[self._lower]
        return m

    def coriolis_matrix(self, q, v) -> np.ndarray:
        """Christoffel Coriolis matrix C(q, v), (nv, nv), N m s/rad: Mdot - 2C is skew-symmetric."""
        q, v = vector("q", q, self.nq), vector("v", v, self.nv)
        with self._lock:
            return pin.computeCoriolisMatrix(self.model, self._data, q, v).copy()

    def gravity(self, q) -> np.ndarray:
        """Generalised gravity g(q), (nv,), N m."""
        q = vector("q", q, self.nq)
        with self._lock:
            return pin.computeGeneralizedGravity(self.model, self._data, q).copy()

    def nonlinear_effects(self, q, v) -> np.ndarray:
        """C(q, v) v + g(q), (nv,), N m."""
        q, v = vector("q", q, self.nq), vector("v", v, self.nv)
        with self._lock:
            return pin.nonLinearEffects(self.model, self._data, q, v).copy()

    def inverse_dynamics(self, q, v, a) -> np.ndarray:
        """tau = M(q) a + C(q, v) v + g(q), (nv,), N m, by RNEA."""
        q, v, a = vector("q", q, self.nq), vector("v", v, self.nv), vector("a", a, self.nv)
        with self._lock:
            return pin.rnea(self.model, self._data, q, v, a).copy()

    def forward_dynamics(self, q, v, tau) -> np.ndarray:
        """Joint acceleration a = M(q)^-1 (tau - C(q, v) v - g(q)), (nv,), rad/s^2, by ABA."""
        q, v, tau = vector("q", q, self.nq), vector("v", v, self.nv), vector("tau", tau, self.nv)
        with self._lock:
            return pin.aba(self.model, self._data, q, v, tau).copy()

    def kinetic_energy(self, q, v) -> float:
        """Kinetic energy 1/2 v^T M(q) v, J."""
        q, v = vector("q", q, self.nq), vector("v", v, self.nv)
        with self._lock:
            return float(pin.computeKineticEnergy(self.model, self._data, q, v))

    def potential_energy(self, q) -> float:
        """Gravitational potential energy, J (zero at the root frame's origin height)."""
        q = vector("q", q, self.nq)
        with self._lock:
            return float(pin.computePotentialEnergy(self.model, self._data, q))

    # parameters -----------------------------------------------------------------------------------
    @property
    def n_parameters(self) -> int:
        """Length of the standard parameter vector, 10 nv."""
        return 10 * self.nv

    def parameter_names(self) -> list[str]:
        """Names of the (10 nv,) standard parameters, e.g. ``"index_proximal.mcx"``."""
        return [f"{body}.{p}" for body in self.body_names for p in PARAMETER_NAMES]

    def parameters(self) -> np.ndarray:
        """(10 nv,) standard inertial parameters, layout in :mod:`prosthand.model.parameters`."""
        return np.concatenate([self.model.inertias[i].toDynamicParameters()
                               for i in range(1, self.model.njoints)])

    def regressor(self, q, v, a) -> np.ndarray:
        """Joint torque regressor Y(q, v, a), (nv, 10 nv): ``Y @ parameters() == inverse_dynamics(q, v, a)``."""
        q, v, a = vector("q", q, self.nq), vector("v", v, self.nv), vector("a", a, self.nv)
        with self._lock:
            y = pin.computeJointTorqueRegressor(self.model, self._data, q, v, a).copy()
        return y if y.ndim == 2 else y.reshape(1, -1)  # Pinocchio returns a one-joint model's (1, 10) as (10,)

    def slotine_li_regressor(self, q, v, vr, ar) -> np.ndarray:
        """Slotine-Li regressor, (nv, 10 nv): ``Y @ parameters() == M(q) ar + C(q, v) vr + g(q)``.

        With the Christoffel C, C(q, v) w is symmetric bilinear in (v, w), so with
        h(v, w) = C(q, v) w the plain regressor Y(q, v, a; g) = Y_M a + Y_h(v, v) + Y_g
        is quadratic in v and linear in (a, g), and, exactly (to round-off)::

            Y_SL = Y(q, (v + vr)/2, ar; g) - Y(q, (vr - v)/2, 0; 0),

        two regressor calls, the second on a private copy of the model without gravity.
        """
        q, v = vector("q", q, self.nq), vector("v", v, self.nv)
        vr, ar = vector("vr", vr, self.nv), vector("ar", ar, self.nv)
        return self.tracking_regressor(q, v, vr - v, ar)

    def slotine_li_unchecked(self, q: np.ndarray, v: np.ndarray, vr: np.ndarray, ar: np.ndarray) -> np.ndarray:
        """:meth:`slotine_li_regressor` without the argument checks (for inner loops)."""
        return self.tracking_regressor(q, v, vr - v, ar)

    def tracking_regressor(self, q: np.ndarray, v: np.ndarray, r: np.ndarray, ar: np.ndarray) -> np.ndarray:
        """Y(q, v, v + r, ar), (nv, 10 nv), unchecked: the Slotine-Li regressor from the filtered error
        r = qr_dot - q_dot (rad/s) the adaptive law already has (its hot path: three vector operations)."""
        half_r = 0.5 * r
        v_mid = v + half_r
        with self._lock:
            y = pin.computeJointTorqueRegressor(self.model, self._data_sl, q, v_mid, ar)  # a fresh copy: ours
            y -= pin.computeJointTorqueRegressor(self._model_still, self._data_still, q, half_r, self._zero_v)
        return y if y.ndim == 2 else y.reshape(1, -1)  # Pinocchio returns a one-joint model's (1, 10) as (10,)

    def check_parameters(self, pi) -> list[BodyConsistency]:
        """Physical consistency of a (10 nv,) parameter vector, one entry per body (pseudo-inertia test).

        Raises:
            InputError: `pi` has the wrong shape, a non-finite entry, or entries whose
                pseudo-inertia overflows (naming the body).
        """
        return check_consistency(vector("pi", pi, self.n_parameters), self.body_names)

    def with_parameters(self, pi, *, check: bool = True) -> "Hand":
        """A new Hand whose bodies carry the (10 nv,) parameters `pi` (same kinematics and gravity).

        Args:
            pi: Standard parameters (layout in :mod:`prosthand.model.parameters`).
            check: Refuse physically inconsistent bodies (the mass matrix could be singular).

        Raises:
            InputError: Wrong shape, non-finite entry, or (with `check`) an inconsistent body.
        """
        pi = vector("pi", pi, self.n_parameters)
        if check:
            bad = [b for b in check_consistency(pi, self.body_names) if not b.consistent]
            if bad:
                raise InputError("pi", f"body '{bad[0].body}' is not physically consistent (pseudo-inertia "
                                 f"eigenvalue {bad[0].min_eigenvalue:.3g}); expected positive definite", pi)
        model = pin.Model(self.model)
        for i in range(1, model.njoints):
            model.inertias[i] = pin.Inertia.FromDynamicParameters(pi[10 * (i - 1):10 * i])
        return Hand(model, self.description)

    # kinematics -----------------------------------------------------------------------------------
    def frame_id(self, frame: str) -> int:
        """Pinocchio's id of the frame named `frame`: a link's, or a joint's (a link when a link and a
        joint share the name, as a URDF allows).

        Raises:
            InputError: `frame` is not a string, or names no link or joint (the message lists the
                fingertips and some links).
        """
        if not isinstance(frame, str):
            raise InputError("frame", f"expected a link or joint name (a str, e.g. "
                             f"'{next(iter(self.fingertip_frames.values()))}'), got {type(frame).__name__} "
                             f"{frame!r}", frame)
        fid = self._frame_ids.get(frame)
        if fid is None:
            raise InputError("frame", f"'{frame}' is not a link or joint of {self.urdf_path}; fingertips: "
                             f"{_listing(sorted(self.fingertip_frames.values()))}; links: "
                             f"{_listing(self.description.links)}", frame)
        return fid

    def frame_position(self, q, frame: str) -> np.ndarray:
        """(3,) position at `q` (nq,) of `frame` (a link or joint name, see :meth:`frame_id`) in the root frame, m.

        Raises:
            InputError: A bad `q` or `frame`.
        """
        q = vector("q", q, self.nq)
        fid = self.frame_id(frame)
        with self._lock:
            pin.forwardKinematics(self.model, self._data, q)
            return pin.updateFramePlacement(self.model, self._data, fid).translation.copy()

    def fingertip_positions(self, q) -> dict[str, np.ndarray]:
        """Digit name to its fingertip position (3,) in the root frame at `q`, m."""
        q = vector("q", q, self.nq)
        with self._lock:
            pin.framesForwardKinematics(self.model, self._data, q)
            return {d: self._data.oMf[k].translation.copy() for d, k in self._fingertip_ids.items()}

    # sub-models ----------------------------------------------------------------------------------
    def digit(self, name: str) -> "Hand":
        """The Hand of one digit alone (the other joints locked at zero), for per-digit queries.

        Raises:
            InputError: `name` is not one of ``digits``.
        """
        if not isinstance(name, str) or name not in self.digits:
            raise InputError("digit", f"{name!r} is not a digit; expected one of {list(self.digits)}", name)
        with self._cache_lock:
            if name not in self._digit_hands:
                keep = {i + 1 for i in self.digits[name]}
                lock = [i for i in range(1, self.model.njoints) if i not in keep]
                reduced = pin.buildReducedModel(self.model, lock, np.clip(self.neutral(), self.lower, self.upper))
                reduced.gravity = self.model.gravity
                self._digit_hands[name] = Hand(reduced, self.description)
            return self._digit_hands[name]

    def geometry_model(self, kind: str = "visual") -> pin.GeometryModel:
        """Pinocchio's ``"visual"`` or ``"collision"`` geometry model, built on first use.

        The mesh files are parsed then (:func:`load_hand` has checked them already).

        Raises:
            URDFError: A mesh the URDF names has gone missing or changed into a file that is not a mesh
                since :func:`load_hand` (naming the link and file).
            InputError: `kind` is neither, or this Hand is a sub-model (:meth:`digit`).
        """
        if not isinstance(kind, str) or kind not in ("visual", "collision"):
            raise InputError("kind", f"expected 'visual' or 'collision', got {kind!r}", kind)
        movable = sum(j.type in ("revolute", "prismatic") for j in self.description.joints.values())
        if self.model.njoints - 1 != movable:
            raise InputError("hand", f"has {self.model.njoints - 1} of the URDF's {movable} joints (a sub-model "
                             "such as Hand.digit()); use the whole hand", self)
        with self._cache_lock:
            if kind not in self._geometry:
                self._geometry[kind] = self._build_geometry(kind)
            return self._geometry[kind]

    def _build_geometry(self, kind: str) -> pin.GeometryModel:
        for mesh in self.description.meshes:
            if mesh.kind != kind:
                continue
            where = f"link '{mesh.link}'"
            if not mesh.path.is_file():
                raise URDFError(self.urdf_path, f"{kind} mesh '{mesh.filename}' is missing: no file {mesh.path}",
                                element=where, value=mesh.filename)
            try:
                with open(mesh.path, "rb") as stream:
                    stream.read(1)
            except OSError as exc:
                raise URDFError(self.urdf_path, f"{kind} mesh '{mesh.filename}' cannot be read ({mesh.path}: "
                                f"{exc.strerror or exc})", element=where, value=mesh.filename) from None
        gtype = pin.GeometryType.VISUAL if kind == "visual" else pin.GeometryType.COLLISION
        try:
            return pin.buildGeomFromUrdfString(self.model, self.description.xml, gtype)
        except (RuntimeError, ValueError) as exc:  # e.g. a mesh file changed since load_hand checked it
            detail = loader_message(exc)
            links = [f"link '{m.link}'" for m in self.description.meshes if m.kind == kind and str(m.path) in detail]
            raise URDFError(self.urdf_path, f"Pinocchio could not load the {kind} geometry ({detail})",
                            element=links[0] if links else None) from None

    def __repr__(self) -> str:
        digits = ", ".join(f"{d}: {len(j)}" for d, j in self.digits.items())
        return f"Hand({self.urdf_path!r}, nq={self.nq}, digits={{{digits}}})"

    def limit_text(self, index: int) -> str:
        """Joint `index`'s limits for people: degrees for revolute joints, metres for prismatic.

        Raises:
            InputError: `index` is not an integer in 0..nq-1.
        """
        index = self._joint_index(index)
        lo, hi = self.lower[index], self.upper[index]
        if self.joint_types[index] == "revolute":
            return f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg"
        return f"[{lo:.4g}, {hi:.4g}] m"
