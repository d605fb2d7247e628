"""The closed-form planar-chain dynamics against Pinocchio, and the printed Appendix A against both.

Three models: the paper's hand, example-robot-data's double pendulum (axes along x,
links along z, an along-axis joint offset) and a generated "twisted" chain (an
unaligned axis, an antiparallel joint, rotated joint frames, centres of mass off the
link axes), so that every offset, sign and lateral term of the closed form is used.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

import prosthand
from prosthand import ChainError, InputError
from prosthand.dynamics import ClosedFormHand, planar_chains
from prosthand.dynamics import base_parameters as bp
from prosthand.dynamics import closed_form as cf
from prosthand.dynamics import printed


N = 1000  # seeded random states per digit


def _nums(xs) -> str:
    return " ".join(repr(float(x)) for x in xs)


def _link(name: str, rng: np.random.Generator) -> str:
    com = rng.uniform(-0.02, 0.04, 3)
    rpy = rng.uniform(-1, 1, 3)
    moments = np.sort(rng.uniform(1.0, 2.0, 3)) * 1e-4  # principal moments obeying the triangle inequality
    return (f'<link name="{name}"><inertial><origin xyz="{_nums(com)}" rpy="{_nums(rpy)}"/>'
            f'<mass value="{float(rng.uniform(0.05, 0.3))!r}"/><inertia ixx="{float(moments[0])!r}" ixy="0" '
            f'ixz="0" iyy="{float(moments[1])!r}" iyz="0" izz="{float(moments[2])!r}"/></inertial></link>')


def twisted_urdf(seed: int = 7) -> str:
    """A 3-link chain of parallel axes in general position: joint 1's axis unaligned in its frame,
    joint 2's axis antiparallel, every joint frame rotated, centres of mass anywhere."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    parts = ['<?xml version="1.0"?><robot name="twisted"><link name="base"/>']
    parts += [_link(f"l{k}", rng) for k in (1, 2, 3)] + ['<link name="tip"/>']
    parent, normal = "base", axis  # normal: joint 1's axis, in the current joint's frame
    for k, sign in zip((1, 2, 3), (1.0, -1.0, 1.0)):
        rotation = pin.rpy.rpyToMatrix(*rng.uniform(-1.5, 1.5, 3))
        normal = axis if k == 1 else rotation.T @ normal
        child_axis = sign * normal
        xyz = rng.uniform(-0.05, 0.08, 3)
        parts.append(f'<joint name="j{k}" type="revolute"><parent link="{parent}"/><child link="l{k}"/>'
                     f'<origin xyz="{_nums(xyz)}" rpy="{_nums(pin.rpy.matrixToRpy(rotation))}"/>'
                     f'<axis xyz="{_nums(child_axis)}"/>'
                     '<limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>')
        parent = f"l{k}"
    parts.append('<joint name="jt" type="fixed"><parent link="l3"/><child link="tip"/>'
                 '<origin xyz="0.04 0.01 0.02" rpy="0.3 0.2 0.1"/></joint></robot>')
    return "".join(parts)


@pytest.fixture(scope="session")
def twisted(tmp_path_factory) -> prosthand.Hand:
    path = tmp_path_factory.mktemp("urdf") / "twisted.urdf"
    path.write_text(twisted_urdf())
    return prosthand.load_hand(path)


@pytest.fixture(params=["hand", "pendulum", "twisted"])
def model(request) -> prosthand.Hand:
    return request.getfixturevalue(request.param)


def states(hand: prosthand.Hand, rng: np.random.Generator, n: int = N) -> tuple[np.ndarray, ...]:
    """q within the limits (or [-pi, pi] where they are equal), v, vr in +-3 rad/s, ar in +-30 rad/s^2."""
    lower = np.where(hand.upper > hand.lower, hand.lower, -np.pi)
    upper = np.where(hand.upper > hand.lower, hand.upper, np.pi)
    q = rng.uniform(lower, upper, (n, hand.nq))
    v, vr = rng.uniform(-3, 3, (2, n, hand.nv))
    return q, v, vr, rng.uniform(-30, 30, (n, hand.nv))


def pinocchio_batch(hand: prosthand.Hand, q, v, vr, ar) -> dict[str, np.ndarray]:
    out = {"M": [], "C": [], "G": [], "f": []}
    pi = hand.parameters()
    for i in range(q.shape[0]):
        out["M"].append(hand.mass_matrix(q[i]))
        out["C"].append(hand.coriolis_matrix(q[i], v[i]))
        out["G"].append(hand.gravity(q[i]))
        out["f"].append(hand.slotine_li_regressor(q[i], v[i], vr[i], ar[i]) @ pi)
    return {k: np.array(x) for k, x in out.items()}


def assert_close(mine, reference, rtol: float = 1e-12) -> None:
    """Equal to `rtol` of the reference's largest entry (the quantity's scale)."""
    reference = np.asarray(reference)
    np.testing.assert_allclose(mine, reference, rtol=0, atol=rtol * np.abs(reference).max())


# ------------------------------------------------------------------------------------------------
# Reading the chains
# ------------------------------------------------------------------------------------------------

def test_hand_chains_read_from_the_urdf(hand):
    chains = planar_chains(hand)
    assert list(chains) == list(hand.digits) == ["thumb", "index", "middle", "ring", "little"]
    lengths = hand.link_lengths()
    for name, chain in chains.items():
        assert chain.n == len(hand.digits[name]) and chain.joint_indices == hand.digits[name]
        for k, joint in enumerate(chain.joint_names):
            link = hand.description.links[hand.description.joints[joint].child]
            assert chain.masses[k] == pytest.approx(link.mass, rel=1e-15)
            assert chain.com_along[k] == pytest.approx(np.linalg.norm(link.com), rel=1e-14)
            assert chain.link_lengths[k] == pytest.approx(lengths[link.name], rel=1e-14)
            assert chain.inertia_zz[k] == pytest.approx(link.inertia[2, 2], rel=1e-14)
        np.testing.assert_allclose(chain.com_across, 0.0, atol=1e-15)
        np.testing.assert_allclose(chain.link_offsets, 0.0, atol=1e-15)
        np.testing.assert_allclose(chain.gravity, [0.0, -9.81], atol=1e-14)  # gravity along -y of every plane
        # The plane's x axis is the digit's direction at q = 0: the fingertip lies along it.
        tip = hand.fingertip_positions(hand.neutral())[name]
        np.testing.assert_allclose(tip, chain.base_origin + chain.base_rotation[:, 0] * chain.link_lengths.sum(),
                                   atol=1e-15)


def test_pendulum_chain_offsets(pendulum):
    chain = planar_chains(pendulum)["joint"]
    joints = pendulum.description.joints
    assert chain.joint_names == ("joint1", "joint2")
    np.testing.assert_allclose(chain.link_angles, [math.pi / 2] * 2, atol=1e-15)  # links along z, axes along x
    np.testing.assert_allclose(chain.link_lengths, [joints["joint2"].xyz[2], 0.2], atol=1e-15)
    np.testing.assert_allclose(chain.axial_offsets, [joints["joint2"].xyz[0], 0.0], atol=1e-15)
    np.testing.assert_allclose(chain.gravity, [0.0, -9.81], atol=1e-14)


def test_twisted_chain_uses_signs_and_offsets(twisted):
    chain = planar_chains(twisted)["j"]
    np.testing.assert_array_equal(chain.joint_signs, [1.0, -1.0, 1.0])
    assert np.all(np.abs(chain.joint_offsets[1:]) > 1e-3) and np.all(np.abs(chain.com_across) > 1e-4)
    assert bp.needs_lateral(chain)


def test_non_planar_chains_are_refused(allegro, tmp_path):
    with pytest.raises(ChainError, match=r"digit 'joint_0.0': joint 'joint_1.0'.*parallel axes"):
        planar_chains(allegro)
    prismatic = twisted_urdf().replace('name="j2" type="revolute"', 'name="j2" type="prismatic"')
    (tmp_path / "p.urdf").write_text(prismatic)
    with pytest.raises(ChainError, match=r"digit 'j': joint 'j2' is prismatic"):
        ClosedFormHand(prosthand.load_hand(tmp_path / "p.urdf"))
    branched = twisted_urdf().replace('<joint name="j3" type="revolute"><parent link="l2"/>',
                                      '<joint name="j3" type="revolute"><parent link="l1"/>')
    (tmp_path / "b.urdf").write_text(branched)
    with pytest.raises(ChainError, match=r"digit 'j': joint 'j3' hangs from 'j1', not from 'j2'"):
        planar_chains(prosthand.load_hand(tmp_path / "b.urdf"))


# ------------------------------------------------------------------------------------------------
# Dynamics against Pinocchio
# ------------------------------------------------------------------------------------------------

def test_chain_dynamics_match_pinocchio(model, rng):
    q, v, vr, ar = states(model, rng)
    ref = pinocchio_batch(model, q, v, vr, ar)
    for chain in planar_chains(model).values():
        idx = list(chain.joint_indices)
        cq, cv, cvr, car = q[:, idx], v[:, idx], vr[:, idx], ar[:, idx]
        C_ref = ref["C"][:, idx][:, :, idx]
        assert_close(cf.mass_matrix(chain, cq), ref["M"][:, idx][:, :, idx])
        assert_close(cf.coriolis_matrix(chain, cq, cv), C_ref, rtol=1e-11)
        assert_close(cf.coriolis_vector(chain, cq, cv), np.einsum("bij,bj->bi", C_ref, cv), rtol=1e-11)
        assert_close(cf.gravity(chain, cq), ref["G"][:, idx])
        y = cf.slotine_li_regressor(chain, cq, cv, cvr, car)
        assert y.shape == (N, chain.n, cf.base_parameters(chain).size)
        assert_close(y @ cf.base_parameters(chain), ref["f"][:, idx])


def test_christoffel_skew_symmetry(model, rng):
    """M_dot - 2 C is skew-symmetric, with M_dot from a central difference of M along v."""
    q, v, _, _ = states(model, rng, 200)
    h = 1e-6
    for chain in planar_chains(model).values():
        idx = list(chain.joint_indices)
        cq, cv = q[:, idx], v[:, idx]
        m_dot = (cf.mass_matrix(chain, cq + h * cv) - cf.mass_matrix(chain, cq - h * cv)) / (2 * h)
        s = m_dot - 2 * cf.coriolis_matrix(chain, cq, cv)
        np.testing.assert_allclose(s + np.swapaxes(s, 1, 2), 0.0, atol=1e-8 * np.abs(m_dot).max())


def test_closed_form_hand_matches_hand(model, rng):
    closed = ClosedFormHand(model)
    assert (closed.nq, closed.nv, closed.joint_names, closed.digits) == (model.nq, model.nv, model.joint_names,
                                                                         model.digits)
    q, v, vr, ar = states(model, rng, 200)
    for i in range(q.shape[0]):
        tau = model.inverse_dynamics(q[i], v[i], ar[i])
        assert_close(closed.mass_matrix(q[i]), model.mass_matrix(q[i]))
        assert_close(closed.coriolis_matrix(q[i], v[i]), model.coriolis_matrix(q[i], v[i]), rtol=1e-11)
        assert_close(closed.gravity(q[i]), model.gravity(q[i]))
        assert_close(closed.nonlinear_effects(q[i], v[i]), model.nonlinear_effects(q[i], v[i]))
        assert_close(closed.inverse_dynamics(q[i], v[i], ar[i]), tau)
        assert_close(closed.forward_dynamics(q[i], v[i], tau), ar[i], rtol=1e-10)
        y = closed.slotine_li_regressor(q[i], v[i], vr[i], ar[i])
        assert y.shape == (model.nv, closed.n_parameters)
        assert_close(y @ closed.parameters(), model.slotine_li_regressor(q[i], v[i], vr[i], ar[i]) @
                     model.parameters())
        np.testing.assert_array_equal(closed.slotine_li_unchecked(q[i], v[i], vr[i], ar[i]), y)
        np.testing.assert_allclose(closed.tracking_regressor(q[i], v[i], vr[i] - v[i], ar[i]), y, rtol=0,
                                   atol=1e-13 * np.abs(y).max())


def test_stacked_regressor_equals_chain_regressor(hand, rng):
    """The whole-hand sparse evaluation and the per-chain kernels give the same matrix, entry by entry."""
    closed = ClosedFormHand(hand, lateral=True)
    q, v, vr, ar = states(hand, rng, 50)
    for i in range(q.shape[0]):
        y = closed.slotine_li_unchecked(q[i], v[i], vr[i], ar[i])
        expected, col = np.zeros_like(y), 0
        for chain in closed.chains.values():
            idx = list(chain.joint_indices)
            block = cf.slotine_li_regressor(chain, q[i, idx], v[i, idx], vr[i, idx], ar[i, idx], lateral=True)[0]
            expected[idx, col:col + block.shape[1]] = block
            col += block.shape[1]
        np.testing.assert_allclose(y, expected, rtol=0, atol=1e-14 * np.abs(expected).max())


# ------------------------------------------------------------------------------------------------
# Base parameters
# ------------------------------------------------------------------------------------------------

def test_base_parameters_formula(hand):
    """ZZ_kR = Izz_k + m_k l_k^2 + (sum_{j>k} m_j) L_k^2, MX_kR = m_k l_k + (sum_{j>k} m_j) L_k, from
    the URDF's own numbers (the validated description, not Pinocchio)."""
    closed = ClosedFormHand(hand)
    assert closed.n_parameters == 28
    values = dict(zip(closed.parameter_names(), closed.parameters()))
    lengths = hand.link_lengths()
    for name, idx in hand.digits.items():
        links = [hand.description.links[hand.body_names[i]] for i in idx]
        for k, link in enumerate(links):
            beyond = sum(other.mass for other in links[k + 1:])
            length, l_k = lengths[link.name], np.linalg.norm(link.com)
            assert values[f"{name}.ZZ{k + 1}R"] == pytest.approx(
                link.inertia[2, 2] + link.mass * l_k**2 + beyond * length**2, rel=1e-14)
            assert values[f"{name}.MX{k + 1}R"] == pytest.approx(link.mass * l_k + beyond * length, rel=1e-14)
    assert closed.parameter_names()[:4] == ["thumb.ZZ1R", "thumb.MX1R", "thumb.ZZ2R", "thumb.MX2R"]


def test_lateral_choice(hand, twisted):
    assert ClosedFormHand(hand, lateral=True).n_parameters == 42
    assert ClosedFormHand(twisted).n_parameters == 9
    assert "j.MY2R" in ClosedFormHand(twisted).parameter_names()
    with pytest.raises(ChainError, match=r"digit 'j': the centre of mass of link \d"):
        ClosedFormHand(twisted, lateral=False)


@pytest.mark.parametrize("lateral", [None, True])
def test_base_map(model, rng, lateral):
    """K pi = pi_b for the model's own pi, and Y_b(K pi) = Y_pinocchio pi for random pi whose centres
    of mass stay on the link axes (anywhere, with the lateral set)."""
    closed = ClosedFormHand(model, lateral=lateral)
    k_map = closed.base_map()
    assert k_map.shape == (closed.n_parameters, 10 * model.nv)
    np.testing.assert_allclose(k_map @ model.parameters(), closed.parameters(), rtol=1e-14, atol=1e-18)
    q, v, vr, ar = states(model, rng, 200)
    for i in range(q.shape[0]):
        pi = random_standard(closed, rng)
        assert_close(closed.slotine_li_unchecked(q[i], v[i], vr[i], ar[i]) @ (k_map @ pi),
                     model.slotine_li_regressor(q[i], v[i], vr[i], ar[i]) @ pi)


def random_standard(closed: ClosedFormHand, rng: np.random.Generator) -> np.ndarray:
    pi = np.zeros(10 * closed.nv)
    for chain in closed.chains.values():
        for k, j in enumerate(chain.joint_indices):
            x, y, normal = chain.plane_axes[k].T
            along = math.cos(chain.link_angles[k]) * x + math.sin(chain.link_angles[k]) * y
            com = rng.uniform(0, 0.05) * along + rng.uniform(-0.02, 0.02) * normal
            if closed.lateral:
                com += rng.uniform(-0.02, 0.02) * np.cross(normal, along)
            mass = rng.uniform(0.01, 0.2)
            a = rng.normal(size=(3, 3)) * 1e-3
            inertia = a @ a.T + mass * (com @ com * np.eye(3) - np.outer(com, com))
            pi[10 * j:10 * j + 10] = [mass, *(mass * com), inertia[0, 0], inertia[0, 1], inertia[1, 1],
                                      inertia[0, 2], inertia[1, 2], inertia[2, 2]]
    return pi


@pytest.mark.parametrize("lateral", [None, True])
def test_base_set_is_identifiable(model, rng, lateral):
    """The stacked regressor over generic states has full column rank: no base parameter is redundant."""
    closed = ClosedFormHand(model, lateral=lateral)
    q, v, vr, ar = states(model, rng, 60)
    stacked = np.vstack([closed.slotine_li_unchecked(*x) for x in zip(q, v, vr, ar)])
    stacked /= np.abs(stacked).max(axis=0)  # columns of kg m^2 and kg m on one scale
    sv = np.linalg.svd(stacked, compute_uv=False)
    assert sv[-1] > 1e-8 * sv[0]


def test_with_parameters_is_the_perturbed_hand(hand, rng):
    pi = hand.parameters().copy()
    for j in range(hand.nv):
        pi[10 * j:10 * j + 10] *= rng.uniform(0.5, 2.0)  # scaling a body keeps it physical
    heavy = hand.with_parameters(pi)
    closed = ClosedFormHand(hand)
    moved = closed.with_parameters(closed.base_map() @ pi)
    np.testing.assert_allclose(moved.parameters(), ClosedFormHand(heavy).parameters(), rtol=1e-14)
    q, v, _, a = states(hand, rng, 20)
    for i in range(q.shape[0]):
        assert_close(moved.inverse_dynamics(q[i], v[i], a[i]), heavy.inverse_dynamics(q[i], v[i], a[i]))
    assert closed.parameters() @ closed.parameters() != moved.parameters() @ moved.parameters()


def test_bad_arguments(hand):
    closed, chain = ClosedFormHand(hand), planar_chains(hand)["index"]
    with pytest.raises(InputError, match="q"):
        closed.mass_matrix(np.zeros(13))
    with pytest.raises(InputError, match="v"):
        closed.coriolis_matrix(np.zeros(14), np.full(14, np.nan))
    with pytest.raises(InputError, match=r"q: expected shape \(N, 3\)"):
        cf.mass_matrix(chain, np.zeros((5, 2)))
    with pytest.raises(InputError, match="base"):
        cf.gravity(chain, np.zeros(3), base=np.ones(5))
    with pytest.raises(InputError, match="base"):
        closed.with_parameters(np.ones(27))


# ------------------------------------------------------------------------------------------------
# The printed Appendix A
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("which", ["hand", "pendulum"])
def test_corrected_appendix_is_the_closed_form(which, request, rng):
    model = request.getfixturevalue(which)
    q, v, _, a = states(model, rng)
    for chain in planar_chains(model).values():
        idx = list(chain.joint_indices)
        m, c, g = printed.appendix_a(chain, q[:, idx], v[:, idx], fix=("D1", "D3", "D4"))
        assert_close(m, cf.mass_matrix(chain, q[:, idx]))
        assert_close(c, cf.coriolis_vector(chain, q[:, idx], v[:, idx]))
        assert_close(g, cf.gravity(chain, q[:, idx]))


def test_printed_errata_are_what_they_claim(hand, rng):
    """Each printed term differs from the closed form by exactly the erratum's term."""
    q, v, _, _ = states(hand, rng)
    thumb, index = planar_chains(hand)["thumb"], planar_chains(hand)["index"]
    p = printed.PaperLinks.from_chain(index)
    qi, vi = q[:, list(index.joint_indices)], v[:, list(index.joint_indices)]
    s2, s23 = np.sin(qi[:, 1]), np.sin(qi[:, 1] + qi[:, 2])
    a, b = p.m[1] * p.L[0] * p.l[1] + p.m[2] * p.L[0] * p.L[1], p.m[2] * p.L[0] * p.l[2]
    d4 = (a * s2 + b * s23) * vi[:, 0] * vi[:, 1]
    extra = printed.index_coriolis_printed(p, qi, vi)[:, 1] - cf.coriolis_vector(index, qi, vi)[:, 1]
    np.testing.assert_allclose(extra, d4, rtol=0, atol=1e-18)
    pt = printed.PaperLinks.from_chain(thumb)
    qt, vt = q[:, list(thumb.joint_indices)], v[:, list(thumb.joint_indices)]
    d3 = pt.m[1] * pt.L[0] * pt.l[1] * np.sin(qt[:, 1]) * vt[:, 0] * vt[:, 1]
    extra = printed.thumb_coriolis_printed(pt, qt, vt)[:, 1] - cf.coriolis_vector(thumb, qt, vt)[:, 1]
    np.testing.assert_allclose(extra, d3, rtol=0, atol=1e-18)
    # D2: eq. (40)'s inertia (about the end) in M counts m l^2 twice; M11 gains sum_k m_k l_k^2.
    m40 = printed.index_mass_matrix_printed(printed.PaperLinks.from_chain(index, "eq40"), qi)
    np.testing.assert_allclose(m40[:, 0, 0] - cf.mass_matrix(index, qi)[:, 0, 0], np.sum(p.m * p.l**2),
                               rtol=1e-12)
    # D1 vanishes when m1 = m2 (the paper's hand) and is g (m1 - m2) l2 cos(q1 + q2) otherwise.
    np.testing.assert_allclose(printed.index_gravity_printed(p, qi), cf.gravity(index, qi), rtol=0, atol=1e-16)
    unequal = printed.PaperLinks(p.m * [1.0, 1.5, 1.0], p.l, p.L, p.Izz, p.g)
    diff = printed.index_gravity_printed(unequal, qi) - printed.index_gravity_printed(unequal, qi, fix=True)
    assert_close(diff[:, 0], p.g * (unequal.m[0] - unequal.m[1]) * p.l[1] * np.cos(qi[:, 0] + qi[:, 1]))


def test_eq40_is_the_inertia_about_the_joint(hand):
    """Eq. (40) with the URDF's cylinder radius and length is Izz + m l^2 of the URDF's links (D2's reading)."""
    root = ET.fromstring(hand.description.xml)
    for chain in planar_chains(hand).values():
        for k, joint in enumerate(chain.joint_names):
            link = root.find(f"link[@name='{hand.description.joints[joint].child}']")
            cylinder = link.find("collision/geometry/cylinder")
            eq40 = printed.eq40_inertia(chain.masses[k], float(cylinder.get("radius")), float(cylinder.get("length")))
            assert eq40 == pytest.approx(chain.inertia_about_joint[k], rel=1e-14)
            assert eq40 == pytest.approx(printed.PaperLinks.from_chain(chain, "eq40").Izz[k], rel=1e-15)


def test_appendix_refuses_what_it_cannot_describe(twisted, hand):
    with pytest.raises(ChainError, match="centres of mass on the link axes"):
        printed.appendix_a(planar_chains(twisted)["j"], np.zeros(3), np.zeros(3))
    with pytest.raises(InputError, match="inertia"):
        printed.PaperLinks.from_chain(planar_chains(hand)["thumb"], "end")


def test_lateral_set_spans_the_standard_regressor(model, rng):
    """With MY_kR, the base set has as many parameters as Pinocchio's standard regressor has rank."""
    closed = ClosedFormHand(model, lateral=True)
    q, v, vr, ar = states(model, rng, 60)
    stacked = np.vstack([model.slotine_li_regressor(*x) for x in zip(q, v, vr, ar)])
    stacked = stacked[:, np.abs(stacked).max(axis=0) > 0]
    sv = np.linalg.svd(stacked / np.abs(stacked).max(axis=0), compute_uv=False)
    assert int(np.sum(sv > 1e-9 * sv[0])) == closed.n_parameters
