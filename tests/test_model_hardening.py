"""The model's hardening of issue 12: geometry count, threads, one-joint hands, shared names, meshes
checked at load, duplicate / miscased / unknown URDF elements, and plain mistakes in Hand's arguments.

Every input is built here: URDF text from the bad-URDF corpus's valid thumb or written out below,
mesh files in ``tmp_path``, seeded random configurations.
"""

from __future__ import annotations

import struct
import sys
import threading
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import prosthand
from prosthand import InputError, URDFError, URDFWarning, load_hand
from prosthand.cli.info import describe
from prosthand.config import SimulateConfig
from prosthand.crosscheck import TOLERANCE, run_crosscheck
from prosthand.dynamics import ClosedFormHand, closed_form
from prosthand.experiment import run
from prosthand.model import meshes
from prosthand.model.urdf import MAX_GEOMETRIES, parse_urdf
from prosthand.simulation import SimulationOptions

from conftest import ALLEGRO, DOUBLE_PENDULUM

THUMB = (Path(__file__).with_name("bad_urdfs") / "valid_thumb.urdf").read_text(encoding="utf-8")
INERTIAL = ('<inertial><mass value="0.0145"/>'
            '<inertia ixx="7.2e-07" ixy="0" ixz="0" iyy="2.3e-06" iyz="0" izz="2.3e-06"/></inertial>')
# One revolute joint whose axis is tilted against the root frame, so that Pinocchio's C (zero for
# one joint) comes out as round-off, not as an exact zero.
ONE_JOINT = f"""<robot name="one">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0" rpy="0.3 0.7 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-1.5" upper="1.5" effort="0.5" velocity="10.0"/>
  </joint>
  <link name="l1">{INERTIAL.replace('<mass', '<origin xyz="0.02 0.001 0.003"/><mass')}</link>
  <joint name="tip_joint" type="fixed">
    <parent link="l1"/><child link="tip"/><origin xyz="0.04 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
"""


def write(tmp_path: Path, text: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def one_joint(tmp_path_factory) -> prosthand.Hand:
    return load_hand(write(tmp_path_factory.mktemp("one"), ONE_JOINT))


# item 10: the number of geometries ------------------------------------------------------------

def boxes_urdf(kind: str, count: int) -> str:
    shapes = f'<{kind}><geometry><box size="0.01 0.01 0.01"/></geometry></{kind}>' * count
    return THUMB.replace('<link name="thumb_tip"/>', f'<link name="thumb_tip">{shapes}</link>')


@pytest.mark.parametrize("kind", ["visual", "collision"])
def test_more_geometries_than_the_cap_are_refused_before_pinocchio(kind, tmp_path):
    path = write(tmp_path, boxes_urdf(kind, MAX_GEOMETRIES + 1 - THUMB.count(f"<{kind}>")))  # cap + 1 in all
    with pytest.raises(URDFError) as info:
        load_hand(path)
    message = str(info.value)
    assert message.startswith(f"{path}: <robot>: ")
    assert f"has {MAX_GEOMETRIES + 1} <{kind}> elements; more than {MAX_GEOMETRIES} are refused" in message


def test_geometries_up_to_the_cap_are_accepted():
    description = parse_urdf(boxes_urdf("visual", MAX_GEOMETRIES - 1))  # and the thumb's own cylinder
    assert description.xml.count("<visual>") == MAX_GEOMETRIES


# item 12: one Hand, many threads --------------------------------------------------------------

THREADS, CALLS = 8, 200


def test_one_hand_shared_by_threads_answers_as_in_one_thread():
    """Every answer from 8 threads equals the single-threaded answer at the same (seeded) state."""
    hand = load_hand()
    rng = np.random.default_rng(1212)
    states = [[(hand.random_configuration(rng), rng.uniform(-3, 3, hand.nv), rng.uniform(-30, 30, hand.nv))
               for _ in range(CALLS)] for _ in range(THREADS)]
    tip = hand.fingertip_frames["index"]

    def answers(q, v, a) -> list[np.ndarray]:
        tips = hand.fingertip_positions(q)
        return [hand.frame_position(q, tip), *(tips[d] for d in sorted(tips)), hand.mass_matrix(q),
                hand.inverse_dynamics(q, v, a), hand.tracking_regressor(q, v, a, a)]

    expected = [[answers(*state) for state in chunk] for chunk in states]
    wrong = [0] * THREADS

    def work(k: int) -> None:
        for state, reference in zip(states[k], expected[k]):
            wrong[k] += any(not np.array_equal(x, y) for x, y in zip(answers(*state), reference))

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as possible: a race shows in a few hundred calls
    try:
        threads = [threading.Thread(target=work, args=(k,)) for k in range(THREADS)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert wrong == [0] * THREADS


def test_threads_share_one_digit_hand_and_one_geometry_model():
    hand = load_hand()
    found: list = []
    barrier = threading.Barrier(4)

    def work() -> None:
        barrier.wait()
        found.append((hand.digit("index"), hand.geometry_model("visual")))

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len({id(d) for d, _ in found}) == 1 and len({id(g) for _, g in found}) == 1


# item 13 (a): a one-joint hand ----------------------------------------------------------------

def test_one_joint_queries_have_the_documented_shapes(one_joint, rng):
    h = one_joint
    q, v, a = h.random_configuration(rng), rng.uniform(-1, 1, 1), rng.uniform(-1, 1, 1)
    assert h.nv == 1 and h.n_parameters == 10
    for matrix in (h.mass_matrix(q), h.coriolis_matrix(q, v)):
        assert matrix.shape == (1, 1)
    for vector in (h.gravity(q), h.nonlinear_effects(q, v), h.inverse_dynamics(q, v, a), h.forward_dynamics(q, v, a)):
        assert vector.shape == (1,)
    y, y_sl = h.regressor(q, v, a), h.slotine_li_regressor(q, v, v, a)
    assert y.shape == y_sl.shape == h.tracking_regressor(q, v, v, a).shape == (1, 10)
    np.testing.assert_allclose(y @ h.parameters(), h.inverse_dynamics(q, v, a), rtol=1e-12)
    np.testing.assert_allclose(y_sl, h.slotine_li_unchecked(q, v, v, a), rtol=0, atol=0)
    assert ClosedFormHand(h).slotine_li_regressor(q, v, v, a).shape == (1, ClosedFormHand(h).n_parameters)


@pytest.mark.parametrize("controller, params", [("adaptive", "standard"), ("adaptive", "base"),
                                                ("computed-torque", "standard"), ("pd", "standard")])
def test_one_joint_hand_runs_and_tracks_under_every_law(one_joint, controller, params):
    """The joint-space cubic over half the joint's range in 1 s, tracked within 2 % of that travel."""
    config = SimulateConfig(controller=controller, params=params, plan={"tf": 1.0},
                            simulation=SimulationOptions(duration=1.0))
    result = run(one_joint, config).result
    travel = float(np.ptp(result.q_desired))
    assert result.t[-1] == 1.0 and travel == pytest.approx(0.5 * (one_joint.upper - one_joint.lower)[0])
    assert np.max(np.abs(result.q - result.q_desired)) < 0.02 * travel
    if controller == "adaptive":
        assert result.state.shape == (result.t.size, ClosedFormHand(one_joint).n_parameters if params == "base"
                                      else 10)


# item 13 (b): a link named like a joint -------------------------------------------------------

SHARED_NAMES = THUMB.replace('name="thumb_ip"', 'name="thumb_distal"').replace('"thumb_tip_joint"', '"thumb_tip"')


def test_a_link_named_like_a_joint(tmp_path):
    path = write(tmp_path, SHARED_NAMES)
    hand = load_hand(path)
    assert hand.joint_names == ["thumb_mcp", "thumb_distal"] and hand.fingertip_frames == {"thumb": "thumb_tip"}
    model, data = hand.model, hand.model.createData()
    q = hand.random_configuration(np.random.default_rng(5))
    pin.framesForwardKinematics(model, data, q)
    for name in ("thumb_tip", "thumb_distal"):  # each the name of a link and of a joint
        link = model.getFrameId(name, pin.FrameType.BODY)
        assert hand.frame_id(name) == link
        np.testing.assert_array_equal(hand.frame_position(q, name), data.oMf[link].translation)
    np.testing.assert_array_equal(hand.fingertip_positions(q)["thumb"], hand.frame_position(q, "thumb_tip"))
    assert hand.link_lengths()["thumb_distal"] == pytest.approx(0.04)
    assert describe(hand)["bodies"][1]["length"] == pytest.approx(0.04)  # prosthand info
    assert run_crosscheck(hand, samples=20).passed
    assert run(hand, SimulateConfig(params="base", simulation=SimulationOptions(duration=0.2))).result.t[-1] > 0


# item 13 (c): the cross-check of a one-joint hand ---------------------------------------------

def test_crosscheck_of_a_one_joint_urdf_passes_on_round_off(tmp_path):
    from prosthand import cli

    path = write(tmp_path, ONE_JOINT)
    assert cli.main(["crosscheck", "--urdf", str(path), "--samples", "50"]) == 0
    checks = {c.quantity: c for c in run_crosscheck(load_hand(path), samples=50).checks}
    assert checks["C (Christoffel)"].max_abs_err > 0  # Pinocchio's round-off against the closed form's exact 0
    assert checks["C (Christoffel)"].max_rel_err <= TOLERANCE


def test_the_zero_floor_still_catches_a_wrong_one_joint_coriolis(tmp_path, monkeypatch):
    """A C off by 1e-12 N m s/rad (1e-8 of the digit's scale, still far above round-off) fails."""
    hand = load_hand(write(tmp_path, ONE_JOINT))
    true_coriolis = closed_form.coriolis_matrix
    monkeypatch.setattr(closed_form, "coriolis_matrix", lambda *args, **kw: true_coriolis(*args, **kw) + 1e-12)
    failed = {c.quantity for c in run_crosscheck(hand, samples=20).checks if not c.passed}
    assert failed == {"C (Christoffel)"}


# item 13 (d): meshes checked when the hand is loaded ------------------------------------------

TETRA = np.array([[0.0, 0, 0], [0.01, 0, 0], [0, 0.02, 0], [0, 0, 0.03]])
FACES = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
MESH_URDF = f"""<robot name="meshy">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <link name="arm">{INERTIAL}
    <visual><geometry><mesh filename="MESH"/></geometry></visual>
  </link>
</robot>
"""


def stl(vertices: np.ndarray = TETRA) -> bytes:
    body = b"".join(struct.pack("<12fH", 0, 0, 0, *vertices[list(face)].ravel(), 0) for face in FACES)
    return b"\0" * 80 + struct.pack("<I", len(FACES)) + body


def mesh_hand(tmp_path: Path, name: str, data: bytes | None) -> Path:
    if data is not None:
        (tmp_path / name).write_bytes(data)
    return write(tmp_path, MESH_URDF.replace("MESH", name), "meshy.urdf")


def test_a_valid_mesh_loads_and_builds(tmp_path):
    hand = load_hand(mesh_hand(tmp_path, "tetra.stl", stl()))
    assert hand.geometry_model("visual").ngeoms == 1


@pytest.mark.parametrize("name, data, expected", [
    ("gone.stl", None, "is missing: no file"),
    ("empty.stl", b"", "is empty"),
    ("random.stl", np.random.default_rng(1213).bytes(500), "is not a mesh Pinocchio can read"),
    ("truncated.stl", stl()[:-20], "is not a mesh Pinocchio can read"),
    ("nan.stl", stl(np.full((4, 3), np.nan)), "has non-finite vertex coordinates"),
    ("latin1.obj", b"# caf\xe9\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "is not UTF-8 text"),
])
def test_a_bad_mesh_is_refused_at_load(tmp_path, name, data, expected):
    path = mesh_hand(tmp_path, name, data)
    with pytest.raises(URDFError) as info:
        load_hand(path)
    message = str(info.value)
    assert message.startswith(f"{path}: link 'arm': visual mesh '{name}' {expected}")
    assert str(tmp_path / name) in message and "\n" not in message


def test_a_folder_or_a_huge_file_as_mesh_is_refused_unread(tmp_path):
    (tmp_path / "folder.stl").mkdir()
    with pytest.raises(URDFError, match=r"link 'arm': visual mesh 'folder.stl' is not a regular file"):
        load_hand(mesh_hand(tmp_path, "folder.stl", None))
    with open(tmp_path / "huge.stl", "wb") as stream:  # sparse: no disk space used
        stream.truncate(meshes.MAX_MESH_BYTES + 1)
    with pytest.raises(URDFError, match=rf"is {meshes.MAX_MESH_BYTES + 1} bytes .* over {meshes.MAX_MESH_BYTES}"):
        load_hand(mesh_hand(tmp_path, "huge.stl", None))


def test_the_mesh_files_together_are_capped(tmp_path, monkeypatch):
    (tmp_path / "a.stl").write_bytes(stl())
    text = MESH_URDF.replace("MESH", "b.stl").replace(
        "</link>", '<collision><geometry><mesh filename="a.stl"/></geometry></collision></link>')
    (tmp_path / "b.stl").write_bytes(stl())
    monkeypatch.setattr(meshes, "MAX_MESH_TOTAL_BYTES", len(stl()) + 1)
    with pytest.raises(URDFError, match=r"link 'arm': collision mesh 'a.stl' brings the URDF's distinct mesh files"):
        load_hand(write(tmp_path, text))


# item 15: duplicate, miscased and unknown elements --------------------------------------------

@pytest.mark.parametrize("where, old, new, element", [
    ("link 'thumb_distal'", "</inertial>\n  </link>\n  <joint name=\"thumb_tip_joint\"",
     "</inertial>\n    " + INERTIAL + "\n  </link>\n  <joint name=\"thumb_tip_joint\"", "inertial"),
    ("joint 'thumb_mcp'", '<axis xyz="0 0 1"/>', '<axis xyz="0 0 1"/><axis xyz="1 0 0"/>', "axis"),
    ("joint 'thumb_tip_joint'", '<origin xyz="0.04 0 0" rpy="0 0 0"/>\n  </joint>\n  <link name="thumb_tip"/>',
     '<origin xyz="0.04 0 0" rpy="0 0 0"/><origin xyz="1 0 0"/>\n  </joint>\n  <link name="thumb_tip"/>', "origin"),
    ("link 'thumb_proximal' inertial", '<mass value="0.01457698991265664"/>',
     '<mass value="0.01457698991265664"/><mass value="1"/>', "mass"),
    ("link 'thumb_proximal' visual", '<geometry><cylinder radius="0.01" length="0.04"/></geometry>',
     '<geometry><cylinder radius="0.01" length="0.04"/></geometry><origin xyz="1 0 0"/>', "origin"),
])
def test_an_element_given_twice_is_refused(where, old, new, element):
    assert THUMB.count(old) >= 1
    with pytest.raises(URDFError, match=rf"^<string>: {where}: has 2 <{element}> elements; expected at most one"):
        parse_urdf(THUMB.replace(old, new, 1))


@pytest.mark.parametrize("where, tag, old", [
    ("link 'thumb_proximal'", "inertial", "inertial>"),  # its start and end tags, the first in the file
    ("joint 'thumb_mcp'", "origin", '<origin xyz="0 0 0"'),
    ("joint 'thumb_ip'", "limit", '<limit lower="-1.3962634015954636"'),
    ("<robot>", "link", '<link name="thumb_tip"'),
])
def test_a_urdf_element_in_the_wrong_case_is_refused(where, tag, old):
    wrong = tag.capitalize()
    text = THUMB.replace(old, old.replace(tag, wrong), 2 if old == "inertial>" else 1)
    assert text != THUMB
    with pytest.raises(URDFError, match=rf"^<string>: {where}: <{wrong}> is not a URDF element \(element names are "
                                        rf"case-sensitive\); did you mean <{tag}>\?$"):
        parse_urdf(text)


def test_unknown_elements_warn_once_and_known_extensions_are_silent():
    unknown = (THUMB.replace("<link name=\"palm\"/>", "<link name=\"palm\"><origin xyz=\"1 0 0\"/></link><foo/>")
               .replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 1"/><stiffness value="3"/>', 1)
               .replace('<mass value="0.01457698991265664"/>', '<mass value="0.01457698991265664"/><volume/>', 1))
    with pytest.warns(URDFWarning) as caught:
        parse_urdf(unknown)
    assert len(caught) == 1
    assert str(caught[0].message) == ("<string>: 4 element(s) that are not part of URDF are ignored: <foo> in "
                                      "<robot>, <origin> in link 'palm', <volume> in link 'thumb_proximal' inertial, "
                                      "<stiffness> in joint 'thumb_mcp'")
    extensions = (THUMB.replace('<robot name="thumb">', '<robot name="thumb" xmlns:drake="http://drake.mit.edu">'
                                '<gazebo reference="palm"/><transmission name="t"/><ros2_control name="r"/>'
                                '<sensor name="s"/><drake:collision_filter_group name="g"/>')
                  .replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 1"/><calibration rising="0"/>'
                           '<safety_controller k_velocity="1"/><dynamics damping="0.1"/>', 1)
                  .replace("<link name=\"palm\"/>", "<link name=\"palm\"><contact><lateral_friction value=\"1\"/>"
                           "</contact></link>"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse_urdf(extensions)


def test_example_robot_data_urdfs_warn_nothing_new():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_hand(DOUBLE_PENDULUM)
        load_hand(ALLEGRO, lenient_inertia=True)
    assert caught and all("triangle inequality" in str(w.message) for w in caught)


# item 18: plain mistakes in the Hand's arguments ----------------------------------------------

def test_overflowing_parameters_name_the_body(hand):
    with pytest.raises(InputError, match=r"^pi: body 'index_proximal': its pseudo-inertia is not finite "
                                         r"\(largest entry pi\[0\] = m = 1e\+308\)"):
        hand.check_parameters(np.full(hand.n_parameters, 1e308))
    huge = hand.check_parameters(np.full(hand.n_parameters, 1e200))  # finite: answered, inconsistent
    assert not any(b.consistent for b in huge) and all(np.isfinite(b.min_eigenvalue) for b in huge)


def test_a_frame_that_is_not_a_name(hand):
    with pytest.raises(InputError, match=r"^frame: expected a link or joint name \(a str, e\.g\. '\w+'\), "
                                         r"got int 123$"):
        hand.frame_position(hand.neutral(), 123)
    with pytest.raises(InputError, match=r"'index_tipp' is not a link or joint of .*; fingertips: 'index_tip', "
                                         r".*; links: 'palm', .*\(\d+ in all\)"):
        hand.frame_position(hand.neutral(), "index_tipp")


WRONG_CALLS = {
    "mass_matrix(None)": lambda h: h.mass_matrix(None),
    "frame_position(None, tip)": lambda h: h.frame_position(None, "index_tip"),
    "frame_position(q, None)": lambda h: h.frame_position(h.neutral(), None),
    "frame_id(bytes)": lambda h: h.frame_id(b"index_tip"),
    "fingertip_positions(str)": lambda h: h.fingertip_positions("q"),
    "regressor(q, None, a)": lambda h: h.regressor(h.neutral(), None, h.neutral()),
    "digit(None)": lambda h: h.digit(None),
    "digit(list)": lambda h: h.digit(["index"]),
    "digit_of_joint(1.5)": lambda h: h.digit_of_joint(1.5),
    "digit_of_joint(True)": lambda h: h.digit_of_joint(True),
    "digit_of_joint(None)": lambda h: h.digit_of_joint(None),
    "digit_of_joint(nq)": lambda h: h.digit_of_joint(h.nq),
    "limit_text(str)": lambda h: h.limit_text("0"),
    "limit_text(-1)": lambda h: h.limit_text(-1),
    "random_configuration(None)": lambda h: h.random_configuration(None),
    "random_configuration(seed)": lambda h: h.random_configuration(42),
    "geometry_model(None)": lambda h: h.geometry_model(None),
    "geometry_model(list)": lambda h: h.geometry_model(["visual"]),
    "with_parameters(None)": lambda h: h.with_parameters(None),
    "check_parameters(str)": lambda h: h.check_parameters("pi"),
}


@pytest.mark.parametrize("call", WRONG_CALLS.values(), ids=WRONG_CALLS.keys())
def test_wrong_argument_types_are_input_errors(hand, call):
    with pytest.raises(InputError) as info:
        call(hand)
    assert "\n" not in str(info.value)


def test_integer_like_joint_indices_still_work(hand):
    assert hand.digit_of_joint(np.int64(0)) == hand.digit_of_joint(0)
    assert hand.limit_text(np.int32(hand.nq - 1)) == hand.limit_text(hand.nq - 1)
