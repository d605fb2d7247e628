"""The Hand's dynamics queries against independent references.

References: the regressor and Slotine-Li identities, CRBA against RNEA columns,
forward against inverse dynamics, finite differences (Mdot, the gradient of the
potential energy), the energy balance of a passive motion, the closed-form double
pendulum, docs/model.md's numbers (Tables 1 and 2, the chosen density and radius),
the solid cylinder's pseudo-inertia, and yourdfpy's reading of the same URDFs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yourdfpy
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

import prosthand
from prosthand import InputError, URDFError

from conftest import ALLEGRO, DOUBLE_PENDULUM

HANDS = ["hand", "pendulum", "allegro"]
URDFS = {"hand": prosthand.default_urdf_path(), "pendulum": DOUBLE_PENDULUM, "allegro": ALLEGRO}
IDENTITY_TOL = 1e-12  # relative

# docs/model.md, Table 1: lengths (m), start angles (deg) and start tips (X, Y) in each digit's plane (m)
LENGTHS = {"thumb": (0.04, 0.04), **{f: (0.04, 0.04, 0.03) for f in ("index", "middle", "ring", "little")}}
START_DEG = {"thumb": (89.48, -59.48), "index": (25.14, 33.15, 16.71), "middle": (25.14, 33.15, 16.71),
             "ring": (25.14, 33.15, 16.71), "little": (17.56, 59.29, -1.85)}
START_TIP = {"thumb": (0.035, 0.060), "index": (0.065, 0.080), "middle": (0.065, 0.080),
             "ring": (0.065, 0.080), "little": (0.055, 0.080)}
START_TIP_TOL = 5e-5  # m: docs/model.md's angles are rounded to 0.01 deg, 3 x 8.7e-5 rad x 0.11 m < 3e-5 m
# docs/model.md, Table 2: the moving-frame reading: T = Rot_x(alpha) Rot_y(beta) Trans(d), alpha = 90 deg
OFFSET = {"thumb": (0.0, 0.0, 0.0), "index": (0.035, 0.0, 0.0), "middle": (0.040, 0.0, -0.020),
          "ring": (0.035, 0.0, -0.040), "little": (0.025, 0.0, -0.060)}
BETA_DEG = {"thumb": 45.0, "index": 0.0, "middle": 0.0, "ring": 0.0, "little": 0.0}
# docs/model.md, Values the paper never gives: radius (m), density (kg/m^3) and their rounded results
RADIUS, DENSITY = 0.010, 1160.0
ROUNDED = {0.04: (0.014577, 2.3080e-6), 0.03: (0.010933, 1.0933e-6)}  # L: (mass kg, transverse kg m^2)


def rel(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(x) - np.asarray(y)) / np.linalg.norm(y))


def state(hand: prosthand.Hand, rng: np.random.Generator, n: int = 3) -> np.ndarray:
    """(n, nq) joint vectors; the identities hold everywhere, not only inside the limits."""
    return rng.uniform(-np.pi, np.pi, (n, hand.nq))


@pytest.fixture(params=HANDS)
def any_hand(request) -> prosthand.Hand:
    return request.getfixturevalue(request.param)


# identities ------------------------------------------------------------------------------------

def test_regressor_identity(any_hand, rng):
    pi = any_hand.parameters()
    assert pi.shape == (10 * any_hand.nv,)
    for q, v, a in zip(*(state(any_hand, rng) for _ in range(3))):
        tau = any_hand.inverse_dynamics(q, v, a)
        assert rel(any_hand.regressor(q, v, a) @ pi, tau) <= IDENTITY_TOL


def test_slotine_li_identity(any_hand, rng):
    pi = any_hand.parameters()
    for q, v, vr, ar in zip(*(state(any_hand, rng) for _ in range(4))):
        expected = any_hand.mass_matrix(q) @ ar + any_hand.coriolis_matrix(q, v) @ vr + any_hand.gravity(q)
        y = any_hand.slotine_li_regressor(q, v, vr, ar)
        assert rel(y @ pi, expected) <= IDENTITY_TOL
        np.testing.assert_array_equal(any_hand.slotine_li_unchecked(q, v, vr, ar), y)
        np.testing.assert_allclose(any_hand.tracking_regressor(q, v, vr - v, ar), y, rtol=0,
                                   atol=1e-13 * np.abs(y).max())


def test_mass_matrix_is_symmetric_positive_definite_and_equals_rnea_columns(any_hand, rng):
    for q in state(any_hand, rng):
        m = any_hand.mass_matrix(q)
        np.testing.assert_array_equal(m, m.T)
        assert np.linalg.eigvalsh(m)[0] > 0
        g = any_hand.gravity(q)
        columns = np.column_stack([any_hand.inverse_dynamics(q, np.zeros(any_hand.nv), e) - g
                                   for e in np.eye(any_hand.nv)])
        assert rel(m, columns) <= IDENTITY_TOL


def test_forward_dynamics_inverts_inverse_dynamics(any_hand, rng):
    for q, v, a in zip(*(state(any_hand, rng) for _ in range(3))):
        tau = any_hand.inverse_dynamics(q, v, a)
        assert rel(any_hand.forward_dynamics(q, v, tau), a) <= 1e-10
        np.testing.assert_allclose(any_hand.nonlinear_effects(q, v), any_hand.inverse_dynamics(q, v, 0 * a),
                                   rtol=1e-13, atol=1e-15 * np.abs(tau).max())


def test_coriolis_is_christoffel(any_hand, rng):
    """Mdot - 2C skew-symmetric, Mdot by central differences; C v + g = the nonlinear effects;
    C(q, v) w = C(q, w) v (Christoffel symbols are symmetric)."""
    h = 1e-6
    for q, v, w in zip(*(state(any_hand, rng) for _ in range(3))):
        c = any_hand.coriolis_matrix(q, v)
        m_dot = (any_hand.mass_matrix(q + h * v) - any_hand.mass_matrix(q - h * v)) / (2 * h)
        n = m_dot - 2 * c
        # scaled by |M| |v|, not |Mdot|, which vanishes at some configurations
        assert np.linalg.norm(n + n.T) <= 1e-8 * np.linalg.norm(any_hand.mass_matrix(q)) * np.linalg.norm(v)
        assert rel(c @ v + any_hand.gravity(q), any_hand.nonlinear_effects(q, v)) <= IDENTITY_TOL
        assert rel(c @ w, any_hand.coriolis_matrix(q, w) @ v) <= 1e-12


def test_gravity_is_the_gradient_of_the_potential_energy(any_hand, rng):
    h = 1e-6
    for q in state(any_hand, rng, 2):
        gradient = [(any_hand.potential_energy(q + h * e) - any_hand.potential_energy(q - h * e)) / (2 * h)
                    for e in np.eye(any_hand.nq)]
        assert rel(gradient, any_hand.gravity(q)) <= 1e-7


def test_kinetic_energy(any_hand, rng):
    for q, v in zip(*(state(any_hand, rng) for _ in range(2))):
        assert math.isclose(any_hand.kinetic_energy(q, v), 0.5 * v @ any_hand.mass_matrix(q) @ v, rel_tol=1e-13)


def passive_energy_drift(hand: prosthand.Hand, q0: np.ndarray, duration: float) -> tuple[float, float]:
    """Integrate tau = 0 from rest at `q0`; (largest |E(t) - E(0)| / largest kinetic energy, that energy in J)."""
    n = hand.nv

    def rhs(_t, x):
        return np.concatenate([x[n:], hand.forward_dynamics(x[:n], x[n:], np.zeros(n))])

    sol = solve_ivp(rhs, (0.0, duration), np.concatenate([q0, np.zeros(n)]), method="DOP853",
                    rtol=1e-12, atol=1e-14, dense_output=False, t_eval=np.linspace(0, duration, 101))
    assert sol.success, sol.message
    kinetic = np.array([hand.kinetic_energy(x[:n], x[n:]) for x in sol.y.T])
    energy = kinetic + np.array([hand.potential_energy(x[:n]) for x in sol.y.T])
    return float(np.max(np.abs(energy - energy[0])) / kinetic.max()), float(kinetic.max())


@pytest.mark.parametrize("name", ["hand", "pendulum"])
def test_passive_motion_conserves_energy(name, request, rng):
    hand = request.getfixturevalue(name)
    drift, kinetic = passive_energy_drift(hand, rng.uniform(-1.0, 1.0, hand.nq), 1.0)
    assert kinetic > 1e-2  # the digits really swing: potential energy is turned into kinetic energy
    assert drift <= 1e-10  # the integrator's rtol is 1e-12; measured about 1e-12


# the hand's structure -----------------------------------------------------------------------

def test_digits(hand):
    assert list(hand.digits) == ["thumb", "index", "middle", "ring", "little"]
    for digit, idx in hand.digits.items():
        names = [hand.joint_names[i] for i in idx]
        joints = ("mcp", "ip") if digit == "thumb" else ("mcp", "pip", "dip")
        assert names == [f"{digit}_{j}" for j in joints]
        assert hand.fingertip_frames[digit] == f"{digit}_tip"
    assert sorted(i for idx in hand.digits.values() for i in idx) == list(range(14))


def test_digits_are_decoupled(hand, rng):
    owner = np.empty(hand.nq, dtype=int)
    for k, idx in enumerate(hand.digits.values()):
        owner[list(idx)] = k
    other = owner[:, None] != owner[None, :]
    for q, v in zip(*(state(hand, rng) for _ in range(2))):
        m, c = hand.mass_matrix(q), hand.coriolis_matrix(q, v)
        assert np.all(m[other] == 0) and np.all(c[other] == 0)
        assert np.all(m[~other] != 0)  # each digit's own block is full
        for idx in hand.digits.values():  # g of a digit does not see the other digits' angles
            moved = q.copy()
            moved[owner != owner[idx[0]]] += 1.0
            np.testing.assert_array_equal(hand.gravity(moved)[list(idx)], hand.gravity(q)[list(idx)])


def test_digit_matches_the_full_hand(hand, rng):
    for q, v, a in zip(*(state(hand, rng, 2) for _ in range(3))):
        for name, idx in hand.digits.items():
            digit, ix = hand.digit(name), list(idx)
            assert digit.joint_names == [hand.joint_names[i] for i in idx]
            np.testing.assert_allclose(digit.mass_matrix(q[ix]), hand.mass_matrix(q)[np.ix_(ix, ix)],
                                       rtol=1e-14, atol=0)
            assert rel(digit.inverse_dynamics(q[ix], v[ix], a[ix]), hand.inverse_dynamics(q, v, a)[ix]) <= 1e-14
            np.testing.assert_allclose(digit.fingertip_positions(q[ix])[name], hand.fingertip_positions(q)[name],
                                       rtol=0, atol=1e-15)


def expected_tip(digit: str, plane_xy: tuple[float, float]) -> np.ndarray:
    """Hand-frame point of `plane_xy` in `digit`'s plane, from docs/model.md's Table 2 reading."""
    rotation = Rotation.from_euler("XY", [90.0, BETA_DEG[digit]], degrees=True).as_matrix()  # Rot_x Rot_y
    base = Rotation.from_euler("X", 90.0, degrees=True).as_matrix() @ np.array(OFFSET[digit])
    return base + rotation @ np.array([plane_xy[0], plane_xy[1], 0.0])


def planar_tip(digit: str, angles_rad) -> tuple[float, float]:
    theta = np.cumsum(angles_rad)
    lengths = np.array(LENGTHS[digit])
    return float(lengths @ np.cos(theta)), float(lengths @ np.sin(theta))


def test_fingertips_at_zero(hand):
    tips = hand.fingertip_positions(hand.neutral())
    for digit in hand.digits:
        np.testing.assert_allclose(tips[digit], expected_tip(digit, (sum(LENGTHS[digit]), 0.0)), rtol=0, atol=1e-15)


def test_fingertips_at_the_papers_start(hand):
    q = hand.neutral()
    for digit, idx in hand.digits.items():
        q[list(idx)] = np.radians(START_DEG[digit])
    tips = hand.fingertip_positions(q)
    for digit in hand.digits:
        np.testing.assert_allclose(tips[digit], expected_tip(digit, planar_tip(digit, np.radians(START_DEG[digit]))),
                                   rtol=0, atol=1e-15)
        np.testing.assert_allclose(tips[digit], expected_tip(digit, START_TIP[digit]), rtol=0, atol=START_TIP_TOL)


def test_masses_inertias_and_lengths(hand):
    lengths = hand.link_lengths()
    for i, body in enumerate(hand.body_names):
        digit = hand.digit_of_joint(i)
        length = LENGTHS[digit][hand.digits[digit].index(i)]
        assert math.isclose(lengths[body], length, rel_tol=1e-15)
        inertia = hand.model.inertias[i + 1]
        mass = DENSITY * math.pi * RADIUS**2 * length
        transverse = mass * RADIUS**2 / 4 + mass * length**2 / 12
        assert math.isclose(inertia.mass, mass, rel_tol=1e-14)
        np.testing.assert_allclose(inertia.lever, [length / 2, 0, 0], rtol=0, atol=1e-17)
        np.testing.assert_allclose(inertia.inertia, np.diag([mass * RADIUS**2 / 2, transverse, transverse]),
                                   rtol=1e-14, atol=1e-22)
        rounded_mass, rounded_transverse = ROUNDED[length]
        assert abs(inertia.mass - rounded_mass) <= 5e-7  # docs/model.md prints 5 significant digits
        assert abs(inertia.inertia[2, 2] - rounded_transverse) <= 5e-11


def test_joint_limits(hand):
    for digit, idx in hand.digits.items():
        limits = [(0, 90), (-80, 0)] if digit == "thumb" else [(0, 90), (0, 110), (0, 80)]
        np.testing.assert_allclose(np.degrees(hand.lower[list(idx)]), [lo for lo, _ in limits], atol=1e-12)
        np.testing.assert_allclose(np.degrees(hand.upper[list(idx)]), [hi for _, hi in limits], atol=1e-12)
    assert np.all(hand.effort > 0) and np.all(hand.velocity > 0)


# parameters -----------------------------------------------------------------------------------

def test_with_parameters_round_trip(hand, rng):
    pi = hand.parameters()
    same = hand.with_parameters(pi)
    np.testing.assert_allclose(same.parameters(), pi, rtol=1e-13, atol=1e-20)
    q, v, a = state(hand, rng, 1)[0], state(hand, rng, 1)[0], state(hand, rng, 1)[0]
    assert rel(same.inverse_dynamics(q, v, a), hand.inverse_dynamics(q, v, a)) <= 1e-13
    assert same.joint_names == hand.joint_names and same.gravity_vector.tolist() == hand.gravity_vector.tolist()


def test_with_parameters_carries_perturbed_parameters(hand, rng):
    pi = hand.parameters()
    scale = np.repeat(rng.uniform(0.5, 2.0, hand.nv), 10)  # each body scaled: still physical
    perturbed = hand.with_parameters(pi * scale)
    np.testing.assert_allclose(perturbed.parameters(), pi * scale, rtol=1e-13, atol=1e-20)
    for q, v, a in zip(*(state(hand, rng) for _ in range(3))):
        tau = perturbed.inverse_dynamics(q, v, a)
        assert rel(hand.regressor(q, v, a) @ (pi * scale), tau) <= IDENTITY_TOL  # Y depends on kinematics only
        assert rel(tau, hand.inverse_dynamics(q, v, a)) > 1e-2
    doubled = hand.with_parameters(2 * pi)
    q = state(hand, rng, 1)[0]
    assert rel(doubled.mass_matrix(q), 2 * hand.mass_matrix(q)) <= 1e-14
    assert rel(doubled.gravity(q), 2 * hand.gravity(q)) <= 1e-14


def test_with_parameters_refuses_an_inconsistent_vector(hand):
    pi = hand.parameters()
    bad = pi.copy()
    bad[10 * 3] *= -1  # body 3 gets a negative mass
    with pytest.raises(InputError, match=f"pi: body '{hand.body_names[3]}' is not physically consistent") as info:
        hand.with_parameters(bad)
    assert info.value.name == "pi"
    unchecked = hand.with_parameters(bad, check=False)
    np.testing.assert_allclose(unchecked.parameters(), bad, rtol=1e-13, atol=1e-20)


def test_check_parameters_against_the_solid_cylinder(hand):
    results = hand.check_parameters(hand.parameters())
    assert [r.body for r in results] == hand.body_names and all(r.consistent for r in results)
    for i, result in enumerate(results):
        digit = hand.digit_of_joint(i)
        length = LENGTHS[digit][hand.digits[digit].index(i)]
        m = DENSITY * math.pi * RADIUS**2 * length
        # pseudo-inertia of a solid cylinder on [0, L] x disc(R) about the joint origin: integral of
        # [r; 1][r; 1]^T dm, second moments m L^2/3 along the axis and m R^2/4 across it
        j = np.zeros((4, 4))
        j[0, 0], j[1, 1], j[2, 2], j[3, 3] = m * length**2 / 3, m * RADIUS**2 / 4, m * RADIUS**2 / 4, m
        j[0, 3] = j[3, 0] = m * length / 2
        assert math.isclose(result.min_eigenvalue, np.linalg.eigvalsh(j)[0], rel_tol=1e-9)
    flat = hand.parameters()
    flat[10 * 5 + 4] = flat[10 * 5 + 6] + flat[10 * 5 + 9] + 1e-6  # Ixx > Iyy + Izz about the joint origin
    assert [r.consistent for r in hand.check_parameters(flat)] == [k != 5 for k in range(hand.nv)]


# input checks ---------------------------------------------------------------------------------

CALLS = {
    "mass_matrix": ("q",), "coriolis_matrix": ("q", "v"), "gravity": ("q",), "nonlinear_effects": ("q", "v"),
    "inverse_dynamics": ("q", "v", "a"), "forward_dynamics": ("q", "v", "tau"), "regressor": ("q", "v", "a"),
    "slotine_li_regressor": ("q", "v", "vr", "ar"), "kinetic_energy": ("q", "v"), "potential_energy": ("q",),
    "fingertip_positions": ("q",),
}


@pytest.mark.parametrize("method,argument", [(m, a) for m, args in CALLS.items() for a in args])
@pytest.mark.parametrize("defect", ["short", "nan", "inf", "matrix", "text"])
def test_input_checks_name_the_argument(hand, method, argument, defect):
    good = np.zeros(hand.nq)
    bad = {"short": np.zeros(hand.nq - 1), "nan": np.where(np.arange(hand.nq) == 4, np.nan, 0.0),
           "inf": np.full(hand.nq, np.inf), "matrix": np.zeros((hand.nq, 1)), "text": "zeros"}[defect]
    args = [bad if a == argument else good for a in CALLS[method]]
    with pytest.raises(InputError) as info:
        getattr(hand, method)(*args)
    assert info.value.name == argument and str(info.value).startswith(f"{argument}: ")


def test_other_input_checks(hand):
    with pytest.raises(InputError, match="^pi: expected shape"):
        hand.with_parameters(np.ones(3))
    with pytest.raises(InputError, match="^pi: entry 0 is nan"):
        hand.check_parameters(np.full(hand.n_parameters, np.nan))
    with pytest.raises(InputError, match="^frame: 'nail'.*thumb_tip"):
        hand.frame_position(hand.neutral(), "nail")
    with pytest.raises(InputError, match="^digit: 'pinky'"):
        hand.digit("pinky")
    with pytest.raises(InputError, match="^gravity: expected shape"):
        prosthand.load_hand(gravity=(0.0, -9.81))


def test_gravity_option(rng):
    sideways = prosthand.load_hand(gravity=(0.0, 9.81, 0.0))
    upright = prosthand.load_hand()
    np.testing.assert_array_equal(sideways.gravity_vector, [0, 9.81, 0])
    q = state(upright, rng, 1)[0]
    assert rel(sideways.gravity(q), upright.gravity(q)) > 0.1


# other robots ---------------------------------------------------------------------------------

def test_double_pendulum_in_closed_form(pendulum, rng):
    """A planar 2R pendulum about x, numbers read from the file by yourdfpy."""
    robot = yourdfpy.URDF.load(str(DOUBLE_PENDULUM), load_meshes=False, build_scene_graph=False).robot
    links = {link.name: link for link in robot.links}
    joints = {joint.name: joint for joint in robot.joints}
    assert pendulum.joint_names == ["joint1", "joint2"] and pendulum.digits == {"joint": (0, 1)}
    for j in ("joint1", "joint2"):
        np.testing.assert_array_equal(joints[j].axis, [1, 0, 0])
    m1, m2 = links["link1"].inertial.mass, links["link2"].inertial.mass
    c1, c2 = links["link1"].inertial.origin[2, 3], links["link2"].inertial.origin[2, 3]
    i1, i2 = links["link1"].inertial.inertia[0, 0], links["link2"].inertial.inertia[0, 0]
    l1 = joints["joint2"].origin[2, 3]
    g = 9.81
    for q1, q2 in state(pendulum, rng, 4):
        m12 = i2 + m2 * (c2**2 + l1 * c2 * math.cos(q2))
        m = np.array([[i1 + m1 * c1**2 + i2 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * math.cos(q2)), m12],
                      [m12, i2 + m2 * c2**2]])
        gravity = -g * np.array([m1 * c1 * math.sin(q1) + m2 * (l1 * math.sin(q1) + c2 * math.sin(q1 + q2)),
                                 m2 * c2 * math.sin(q1 + q2)])
        assert rel(pendulum.mass_matrix([q1, q2]), m) <= 1e-14
        assert rel(pendulum.gravity([q1, q2]), gravity) <= 1e-14


def test_allegro_needs_lenient_inertia(allegro):
    with pytest.raises(URDFError, match=r"link 'link_3\.0' inertial: .*triangle inequality.*lenient_inertia=True"):
        prosthand.load_hand(ALLEGRO)
    assert allegro.nq == 16 and len(allegro.digits) == 4
    assert all(len(idx) == 4 for idx in allegro.digits.values())


def _homogeneous(xyz, rpy) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()  # URDF rpy: fixed axes, Rz Ry Rx
    t[:3, 3] = xyz
    return t


@pytest.mark.parametrize("name", HANDS)
def test_parser_agrees_with_yourdfpy(name, request):
    """Our reading of each file (and Pinocchio's model built from it) against yourdfpy's."""
    hand = request.getfixturevalue(name)
    robot = yourdfpy.URDF.load(str(URDFS[name]), load_meshes=False, build_scene_graph=False).robot
    theirs = {j.name: j for j in robot.joints}
    ours = hand.description.joints
    assert list(ours) == [j.name for j in robot.joints]
    for joint in ours.values():
        other = theirs[joint.name]
        assert (joint.type, joint.parent, joint.child) == (other.type, other.parent, other.child)
        origin = np.eye(4) if other.origin is None else other.origin
        np.testing.assert_allclose(_homogeneous(joint.xyz, joint.rpy), origin, rtol=0, atol=1e-15)
        if joint.type != "fixed":
            np.testing.assert_allclose(joint.axis, other.axis / np.linalg.norm(other.axis), rtol=0, atol=1e-15)
            limit = other.limit
            assert (joint.lower, joint.upper, joint.effort, joint.velocity) == (
                limit.lower, limit.upper, limit.effort, limit.velocity)
    for link in robot.links:
        spec = hand.description.links[link.name]
        if link.inertial is None or not link.inertial.mass:
            assert spec.mass == 0.0
            continue
        assert spec.mass == link.inertial.mass
        np.testing.assert_allclose(spec.com, link.inertial.origin[:3, 3], rtol=0, atol=1e-15)
        np.testing.assert_allclose(spec.inertia, link.inertial.inertia, rtol=0, atol=1e-18)
    # Pinocchio's joint placements: the URDF origins composed through fixed joints up to the moving parent
    parent_of = {j.child: j for j in robot.joints}
    for joint in robot.joints:
        if joint.type == "fixed":
            continue
        placement, link = (np.eye(4) if joint.origin is None else joint.origin), joint.parent
        while link in parent_of and parent_of[link].type == "fixed":
            fixed = parent_of[link]
            placement = (np.eye(4) if fixed.origin is None else fixed.origin) @ placement
            link = fixed.parent
        built = hand.model.jointPlacements[hand.model.getJointId(joint.name)]
        np.testing.assert_allclose(built.homogeneous, placement, rtol=0, atol=1e-14)


def test_geometry_models_hold_the_urdf_shapes(hand):
    """Visual and collision models: the palm box and one cylinder per link, radius 0.010 m, length L; the
    collision model also a 3 mm fingertip pad per digit, a sphere at the digit's tip frame."""
    import pinocchio as pin

    lengths = hand.link_lengths()
    for kind in ("visual", "collision"):
        geom = hand.geometry_model(kind)
        assert geom is hand.geometry_model(kind)  # built once
        pads = [obj for obj in geom.geometryObjects if hand.model.frames[obj.parentFrame].name.endswith("_tip")]
        assert geom.ngeoms == 1 + hand.nv + len(pads)
        assert len(pads) == (len(hand.digits) if kind == "collision" else 0)
        for obj in geom.geometryObjects:
            frame = hand.model.frames[obj.parentFrame].name
            if frame == "palm":
                continue
            if obj in pads:  # centred on the tip frame (placements are in the parent joint's frame)
                assert type(obj.geometry).__name__ == "Sphere" and obj.geometry.radius == pytest.approx(0.003)
                assert np.allclose(obj.placement.translation, hand.model.frames[obj.parentFrame].placement.translation)
                continue
            assert obj.geometry.radius == pytest.approx(0.010)
            assert 2 * obj.geometry.halfLength == pytest.approx(lengths[frame])
    with pytest.raises(InputError, match="kind"):
        hand.geometry_model("inertial")
    with pytest.raises(InputError, match="sub-model"):
        hand.digit("index").geometry_model()
    assert isinstance(pin.GeometryModel(), type(hand.geometry_model()))
