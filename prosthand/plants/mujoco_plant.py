"""The contact plant: MuJoCo reading the project's URDF, with the rod, its support and fingertip contacts.

The hand is the URDF's, as Pinocchio reads it: MuJoCo imports the same file, and
:class:`MujocoPlant` then makes the two engines the same mechanism:

- every body's mass, centre of mass and inertia are set from the Pinocchio model the
  plant is built from (so a perturbed :class:`~prosthand.model.Hand` is honoured), and
  inertias are never derived from geometry (``inertiafromgeom`` off: MuJoCo would give the
  massless fingertip pads the mass of water spheres, 0.8 % of a distal link);
- joint armature, damping and friction loss are zero and joint limits are off (the
  Pinocchio plant has no joint stops either; the paper's plan leaves the little finger's
  DIP range, a violation the plan reports, not a wall the hand hits);
- gravity is the URDF world's, (0, 0, -9.81) m/s^2 (REP-103).

M(q) and g(q) then agree with Pinocchio's to round-off (``tests/test_contact_plant.py``:
about 1e-15 relative over seeded random configurations).

Contact geometry: the fingertip pads (spheres named ``<digit>_pad`` in the URDF's
collision geometry) are the only hand geometry that collides, and only with the object;
the link cylinders (radius 10 mm, fatter than the 10 mm rod) and the palm collide with
nothing. The object is a free box (:class:`Rod`) with its own mass and friction (the pads
take the same coefficient, so the pad-rod pair's friction is the rod's), held at its
initial pose by a weld equality constraint (the support) until :meth:`release_support`.

Contact model (MuJoCo's soft constraints; docs/model.md, Contact): elliptic friction cones,
``condim = 3`` (point contacts with Coulomb friction), the Newton solver, and
``noslip_iterations`` (default 10) of MuJoCo's no-slip post-processing, which removes the
creep that soft friction otherwise lets a squeezed object make under its weight. The
integrator is MuJoCo's RK4 with a 0.25 ms step by default: with the torque held it keeps
the free motion within 1e-6 deg of the Pinocchio plant (the test asks 0.01 deg over 20 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from .._reading import expect_type
from ..errors import ConfigError, InputError, URDFError
from ..model import Hand
from .base import Plant, substeps

__all__ = ["Rod", "MujocoPlant", "ContactSample", "PAD_SUFFIX", "MAX_OBJECT_MASS", "MAX_FRICTION", "MAX_OBJECT_SIZE",
           "INTEGRATORS"]

PAD_SUFFIX = "_pad"
"""A digit's fingertip pad is the URDF collision element named ``<digit>_pad``."""
MAX_OBJECT_MASS = 100.0
"""Heaviest object, kg (a hand of 0.2 kg lifts a few hundred grams; beyond 100 kg the contact solver's
conditioning, not the hand, decides the result)."""
MAX_FRICTION = 10.0
"""Largest friction coefficient (rubber on rubber is about 1 to 2)."""
MAX_OBJECT_SIZE = 1.0
"""Largest edge of the object, m."""
INTEGRATORS = {"RK4": mujoco.mjtIntegrator.mjINT_RK4, "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
               "Euler": mujoco.mjtIntegrator.mjINT_EULER}
_ROD_RGBA = (0.30, 0.55, 0.35, 1.0)
FAULT_EVERY = 10  # control periods between the checks of MuJoCo's warnings and of the pads' penetration
SUPPORT_TIMECONST = 0.005  # s, the support weld's time constant (MuJoCo's solref[0])
PAD_TIMECONST = 0.004
"""s, the pad contacts' time constant (MuJoCo's solref[0]; its default, 0.02 s, let a 5 g rod squeezed by 1 N
sink 2.2 mm into the 3 mm pads; MuJoCo asks for at least two steps per time constant)."""


def _positive(key: str, value, high: float, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(value) and 0 < value <= high):
        raise ConfigError(key, f"expected a positive finite number of at most {high:g} {unit}, got {value!r}", value)
    return float(value)


@dataclass(frozen=True)
class Rod:
    """The grasped object: a box on a support, free once the support is released.

    Attributes:
        mass: kg, in (0, MAX_OBJECT_MASS].
        friction: Coulomb coefficient between the pads and the rod, in (0, MAX_FRICTION].
        size: (3,) edge lengths along X, Y, Z of the hand frame, m, each in (0, MAX_OBJECT_SIZE]
            (default the paper's 10 x 100 x 10 mm, long axis Y).
        centre: (3,) initial centre in the hand frame, m (default the scene's rod,
            ``prosthand.visualization.objects.PAPER_ROD``).

    Raises:
        ConfigError: A value that is not a positive finite number in range (named ``object.mass``,
            ``object.friction``, ``object.size``, ``object.centre``).
    """

    mass: float = 0.05
    friction: float = 0.8
    size: tuple[float, float, float] = (0.010, 0.100, 0.010)
    centre: tuple[float, float, float] = (0.040, 0.030, 0.060)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", _positive("object.mass", self.mass, MAX_OBJECT_MASS, "kg"))
        object.__setattr__(self, "friction", _positive("object.friction", self.friction, MAX_FRICTION, ""))
        for key, low_ok in (("size", False), ("centre", True)):
            value = getattr(self, key)
            try:
                a = tuple(float(x) for x in value)
            except (TypeError, ValueError):
                raise ConfigError(f"object.{key}", f"expected three numbers (m), got {value!r}", value) from None
            if len(a) != 3 or not all(math.isfinite(x) for x in a):
                raise ConfigError(f"object.{key}", f"expected three finite numbers (m), got {value!r}", value)
            if not low_ok:
                a = tuple(_positive(f"object.{key}", x, MAX_OBJECT_SIZE, "m") for x in a)
            elif max(abs(x) for x in a) > 10.0:
                raise ConfigError(f"object.{key}", f"{a} is more than 10 m from the hand", value)
            object.__setattr__(self, key, a)

    def inertia(self) -> np.ndarray:
        """(3,) principal moments of inertia of the solid box about its centre, kg m^2."""
        x, y, z = self.size
        return self.mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])


@dataclass(frozen=True)
class ContactSample:
    """The pad-object contacts at one instant, per digit (in the plant's digit order).

    Attributes:
        force: (n_digits, 3) force each pad exerts on the object, hand frame, N (zero without contact).
        normal: (n_digits,) normal component, N (>= 0). tangential: (n_digits,) |tangential|, N.
        in_contact: (n_digits,) bool: the pad touches the object.
        point: (n_digits, 3) contact point (mean over the pad's contacts), m; NaN without contact.
        depth: (n_digits,) largest penetration, m (>= 0).
    """

    force: np.ndarray
    normal: np.ndarray
    tangential: np.ndarray
    in_contact: np.ndarray
    point: np.ndarray
    depth: np.ndarray


class MujocoPlant(Plant):
    """The hand of `hand` in MuJoCo, optionally with a rod held by a support (see the module docstring).

    Args:
        hand: The model whose URDF MuJoCo reads and whose (possibly perturbed) inertias it takes.
        rod: The object, or ``None`` for the hand alone (free motion, no contact).
        timestep: MuJoCo's step, s (default 2.5e-4).
        integrator: ``"RK4"`` (default), ``"implicitfast"`` or ``"Euler"``.
        noslip_iterations: MuJoCo's no-slip iterations (default 10; 0 is plain soft friction).

    Raises:
        InputError: Arguments of the wrong type or range.
        URDFError: The URDF lacks a digit's fingertip pad (a collision element ``<digit>_pad``) while a
            rod is asked for, or MuJoCo cannot read it.
    """

    name = "mujoco"

    def __init__(self, hand: Hand, rod: Rod | None = None, *, timestep: float = 2.5e-4, integrator: str = "RK4",
                 noslip_iterations: int = 10) -> None:
        expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
        if rod is not None:
            expect_type("rod", rod, Rod, "a prosthand.plants.Rod")
        if isinstance(timestep, bool) or not isinstance(timestep, (int, float)) or not 0 < timestep < 0.1:
            raise InputError("timestep", f"expected a step in (0, 0.1) s, got {timestep!r}", timestep)
        if integrator not in INTEGRATORS:
            raise InputError("integrator", f"expected one of {', '.join(INTEGRATORS)}, got {integrator!r}", integrator)
        if isinstance(noslip_iterations, bool) or not isinstance(noslip_iterations, int) or not 0 <= noslip_iterations <= 1000:
            raise InputError("noslip_iterations", f"expected an integer in [0, 1000], got {noslip_iterations!r}",
                             noslip_iterations)
        self.hand, self.rod, self.timestep = hand, rod, float(timestep)
        self.nv, self.joint_names, self.effort = hand.nv, list(hand.joint_names), np.array(hand.effort)
        self.digits = list(hand.digits)
        self.spec = self._build_spec(integrator, noslip_iterations)
        try:
            self.model = self.spec.compile()
        except ValueError as exc:
            raise URDFError(hand.urdf_path, f"MuJoCo cannot compile it: {exc}") from None
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.joint_names]
        self._qadr = np.array([m.jnt_qposadr[j] for j in jid])
        self._dofadr = np.array([m.jnt_dofadr[j] for j in jid])
        self._pad_geoms = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, d + PAD_SUFFIX) for d in self.digits])
        if rod is not None:
            self._rod_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "rod")
            self._rod_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "rod")
            self._rod_qadr = m.jnt_qposadr[m.body_jntadr[self._rod_body]]
            self._support = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "support")
        self._force6 = np.zeros(6)
        self._pad_slot = {int(g): k for k, g in enumerate(self._pad_geoms)}
        self._substeps: dict[float, int] = {}
        self._fault_calls = 0
        self.pad_radius = float(np.min(m.geom_size[self._pad_geoms, 0])) if self._pad_geoms.min() >= 0 else 0.0
        self.reset(np.zeros(self.nv), np.zeros(self.nv))

    # building ---------------------------------------------------------------------------------
    def _build_spec(self, integrator: str, noslip_iterations: int) -> mujoco.MjSpec:
        hand = self.hand
        try:
            spec = mujoco.MjSpec.from_file(str(hand.urdf_path))
        except ValueError as exc:
            raise URDFError(hand.urdf_path, f"MuJoCo cannot read it: {exc}") from None
        spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
        opt = spec.option
        opt.timestep, opt.integrator = self.timestep, INTEGRATORS[integrator]
        opt.gravity = hand.gravity_vector
        opt.cone, opt.noslip_iterations = mujoco.mjtCone.mjCONE_ELLIPTIC, noslip_iterations
        for joint in spec.joints:
            joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
            joint.armature, joint.frictionloss = 0.0, 0.0
            joint.damping = np.zeros_like(np.asarray(joint.damping)) if np.ndim(joint.damping) else 0.0
        self._set_inertias(spec)
        pads = {g.name: g for g in spec.geoms if g.name.endswith(PAD_SUFFIX)}
        missing = [d for d in self.digits if d + PAD_SUFFIX not in pads]
        if missing and self.rod is not None:
            raise URDFError(hand.urdf_path, f"digit '{missing[0]}' has no fingertip pad (a <collision> named "
                            f"'{missing[0]}{PAD_SUFFIX}'); the contact plant needs one per digit "
                            "(urdf/generate.py writes them)")
        friction = self.rod.friction if self.rod is not None else 1.0
        for geom in spec.geoms:  # only the pads collide, and only with the object
            is_pad = geom.name in pads
            geom.contype, geom.conaffinity = (1 if is_pad else 0), 0
            geom.condim, geom.margin = 3, 0.0
            if is_pad:
                geom.friction, geom.solref = [friction, 0.0, 0.0], [PAD_TIMECONST, 1.0]
        if self.rod is not None:
            self._add_rod(spec)
        return spec

    def _set_inertias(self, spec: mujoco.MjSpec) -> None:
        """Each moving body's inertia from the Pinocchio model; fixed children (merged into their parent by
        both engines) massless, since Pinocchio's body inertia already holds theirs."""
        hand = self.hand
        by_name = {name: hand.model.inertias[k + 1] for k, name in enumerate(hand.body_names)}
        for body in spec.bodies:
            if body.name == "world" or body.name == "":
                continue
            body.explicitinertial = True
            inertia = by_name.get(body.name)
            if inertia is None:
                body.mass, body.ipos, body.inertia = 0.0, [0, 0, 0], [0, 0, 0]
                continue
            i = np.asarray(inertia.inertia)
            body.mass, body.ipos = float(inertia.mass), np.asarray(inertia.lever)
            body.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]

    def _add_rod(self, spec: mujoco.MjSpec) -> None:
        rod = self.rod
        body = spec.worldbody.add_body(name="rod", pos=list(rod.centre))
        body.explicitinertial, body.mass, body.ipos = True, rod.mass, [0, 0, 0]
        body.inertia = rod.inertia()
        body.add_freejoint(name="rod")
        body.add_geom(name="rod", type=mujoco.mjtGeom.mjGEOM_BOX, size=[s / 2 for s in rod.size],
                      contype=0, conaffinity=1, condim=3, friction=[rod.friction, 0.0, 0.0],
                      solref=[PAD_TIMECONST, 1.0], rgba=list(_ROD_RGBA))
        # body1 the world, body2 the rod (the other order lets a weld to the world drift, measured: 14 mm in
        # 0.1 s); the rod's pose in the world frame, torque scale 1; stiffer than the default (0.02 s) so that
        # the held rod sags 0.02 mm, not 0.4 mm, before its release
        weld = spec.add_equality(name="support", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                                 name1="world", name2="rod", solref=[SUPPORT_TIMECONST, 1.0])
        data = np.zeros(np.size(weld.data))
        data[3:6], data[6], data[10], data[11:] = rod.centre, 1.0, 1.0, 1.0
        weld.data = data

    # the Plant interface ----------------------------------------------------------------------
    def reset(self, q, v) -> None:
        from .._arrays import vector

        q, v = vector("q", q, self.nv), vector("v", v, self.nv)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._qadr], self.data.qvel[self._dofadr] = q, v
        mujoco.mj_forward(self.model, self.data)

    def step(self, tau, duration: float) -> None:
        n = self._substeps.get(duration)
        if n is None:
            n = self._substeps[duration] = substeps(duration, self.timestep)
        self.data.qfrc_applied[self._dofadr] = tau
        mujoco.mj_step(self.model, self.data, nstep=n)

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def q(self) -> np.ndarray:
        return self.data.qpos[self._qadr].copy()

    @property
    def v(self) -> np.ndarray:
        return self.data.qvel[self._dofadr].copy()

    def fault(self) -> tuple[str, str | None] | None:
        """Checked every :data:`FAULT_EVERY` calls (a call a control period): a penetration grows over many."""
        self._fault_calls += 1
        if self._fault_calls % FAULT_EVERY:
            return None
        d = self.data
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
            return "MuJoCo reports a non-finite acceleration (the contact solver failed)", None
        if self.rod is None:
            return None
        if not math.isfinite(d.qpos @ d.qpos + d.qvel @ d.qvel):
            return "non-finite state of the object", None
        if d.ncon and -float(d.contact.dist[:d.ncon].min()) > self.pad_radius:
            contacts = self.contacts()
            k = int(np.argmax(contacts.depth))
            if contacts.depth[k] > self.pad_radius:
                return (f"penetration blow-up: the {self.digits[k]} pad is {1e3 * contacts.depth[k]:.3g} mm inside "
                        f"the object (more than its radius, {1e3 * self.pad_radius:.3g} mm)", self.digits[k])
        return None

    # the object and the contacts --------------------------------------------------------------
    def release_support(self) -> None:
        """Remove the rod's support (deactivate the weld): from now on only the pads hold it."""
        if self.rod is None:
            raise InputError("rod", "this plant has no object to release")
        self.data.eq_active[self._support] = 0

    @property
    def support_active(self) -> bool:
        return self.rod is not None and bool(self.data.eq_active[self._support])

    def object_pose(self) -> np.ndarray:
        """(7,) the rod's centre (m) and orientation quaternion (w, x, y, z) in the hand frame."""
        if self.rod is None:
            raise InputError("rod", "this plant has no object")
        return self.data.qpos[self._rod_qadr:self._rod_qadr + 7].copy()

    def touching(self) -> np.ndarray:
        """(n_digits,) bool: each digit's pad touches the object now (binary contact sensing, no forces)."""
        out = np.zeros(len(self.digits), dtype=bool)
        d = self.data
        if self.rod is None or d.ncon == 0:
            return out
        rod, slot = self._rod_geom, self._pad_slot
        for g1, g2 in d.contact.geom[:d.ncon].tolist():
            k = slot.get(g2 if g1 == rod else g1 if g2 == rod else -1)
            if k is not None:
                out[k] = True
        return out

    def contacts(self) -> ContactSample:
        """The pad-object contact forces now (:class:`ContactSample`; MuJoCo's ``mj_contactForce`` per contact)."""
        n = len(self.digits)
        force, point, count = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n)
        normal, depth = np.zeros(n), np.zeros(n)
        d, m = self.data, self.model
        if self.rod is not None and d.ncon:
            contact = d.contact
            geoms, frames = contact.geom[:d.ncon], contact.frame[:d.ncon].reshape(-1, 3, 3)
            positions, dists, rod, slot = contact.pos[:d.ncon], contact.dist[:d.ncon], self._rod_geom, self._pad_slot
            for i, (g1, g2) in enumerate(geoms.tolist()):
                k = slot.get(g2 if g1 == rod else g1 if g2 == rod else -1)
                if k is None:
                    continue
                mujoco.mj_contactForce(m, d, i, self._force6)
                # frame rows: the normal (from geom1 to geom2), two tangents; the force geom1 exerts on geom2
                on_second = frames[i].T @ self._force6[:3]
                force[k] += on_second if g2 == rod else -on_second
                normal[k] += self._force6[0]
                point[k] += positions[i]
                count[k] += 1
                depth[k] = max(depth[k], -float(dists[i]))
        in_contact = count > 0
        point[in_contact] /= count[in_contact, None]
        point[~in_contact] = np.nan
        outward = np.einsum("ij,ij->i", force, force) - normal**2
        return ContactSample(force=force, normal=normal, tangential=np.sqrt(np.maximum(outward, 0.0)),
                             in_contact=in_contact, point=point, depth=depth)

    def mass_matrix(self, q) -> np.ndarray:
        """(nv, nv) MuJoCo's joint-space inertia matrix at `q` (hand order), kg m^2 (the state is kept)."""
        return self._at(q, lambda: self._full_m())

    def gravity(self, q) -> np.ndarray:
        """(nv,) MuJoCo's generalised gravity at `q` with zero speed, N m (the state is kept)."""
        return self._at(q, lambda: self.data.qfrc_bias[self._dofadr].copy(), zero_speed=True)

    def _full_m(self) -> np.ndarray:
        full = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, full)
        return full[np.ix_(self._dofadr, self._dofadr)]

    def _at(self, q, read, zero_speed: bool = False):
        from .._arrays import vector

        d = self.data
        saved = (d.qpos.copy(), d.qvel.copy())
        try:
            d.qpos[self._qadr] = vector("q", q, self.nv)
            if zero_speed:
                d.qvel[:] = 0.0
            mujoco.mj_forward(self.model, d)
            return read()
        finally:
            d.qpos[:], d.qvel[:] = saved
            mujoco.mj_forward(self.model, d)
