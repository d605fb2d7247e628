"""The meshcat scene export, checked from the file it writes.

The embedded meshcat commands are decoded from the HTML and compared with an independent
reading of the URDF by yourdfpy (its own parser and forward kinematics): every visual's
shape, colour and placement, every animation key, and the camera's view of the whole scene.
The no-listener guarantee is checked with an audit hook in a fresh interpreter.
"""

from __future__ import annotations

import base64
import json
import math
import os
import re
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import umsgpack
import yourdfpy
from scipy.spatial.transform import Rotation

import prosthand
from prosthand.cli import main
from prosthand.errors import InputError, OutputError, URDFError
from prosthand.visualization import PAPER_ROD, Box, Sphere, export_scene
from prosthand.visualization.page import viewer_script_path

from conftest import DOUBLE_PENDULUM

# The paper's start angles (deg, docs/model.md, Table 1), by digit; the little DIP's -1.85 deg is
# outside its own limit, as the paper's data are.
START_DEG = {"thumb": (89.48, -59.48), "index": (25.14, 33.15, 16.71), "middle": (25.14, 33.15, 16.71),
             "ring": (25.14, 33.15, 16.71), "little": (17.56, 59.29, -1.85)}
FLOAT32 = 2e-6  # the commands carry single-precision floats: m and unit-quaternion entries


def start_pose(hand: prosthand.Hand) -> np.ndarray:
    q = np.zeros(hand.nq)
    for digit, angles in START_DEG.items():
        q[list(hand.digits[digit])] = np.radians(angles)
    return q


def closing_motion(hand: prosthand.Hand, duration: float = 2.0, samples: int = 101):
    """t (N,) s and q (N, nq) rad: a smooth (cubic) motion from zero to the paper's start angles."""
    t = np.linspace(0.0, duration, samples)
    s = t / duration
    return t, np.outer(3 * s**2 - 2 * s**3, start_pose(hand))


def commands(path: Path) -> list[dict]:
    """The meshcat commands embedded in an exported page, decoded."""
    text = path.read_text(encoding="utf-8")
    encoded = json.loads(re.search(r"var commands = (\[.*?\]);", text).group(1))
    return [umsgpack.unpackb(base64.b64decode(e)) for e in encoded]


def camera_target(path: Path) -> np.ndarray:
    text = path.read_text(encoding="utf-8")
    return np.array(json.loads(re.search(r"var cameraTarget = (\[.*?\]);", text).group(1)))


def by_type(cmds: list[dict], kind: str) -> dict[str, dict]:
    return {c["path"]: c for c in cmds if c["type"] == kind}


def matrix(command: dict) -> np.ndarray:
    return np.array(command["matrix"], dtype=float).reshape(4, 4).T  # three.js order is column-major


def reference(urdf: Path, hand: prosthand.Hand, q: np.ndarray) -> yourdfpy.URDF:
    robot = yourdfpy.URDF.load(str(urdf), load_meshes=False, build_collision_scene_graph=False)
    robot.update_cfg(dict(zip(hand.joint_names, q)))
    return robot


def visual_of(robot: yourdfpy.URDF, node: str):
    """yourdfpy's link and visual for a scene node named '<link>_<index>' (Pinocchio's naming)."""
    link, index = node.rsplit("_", 1)
    return link, robot.link_map[link].visuals[int(index)]


def visual_world(robot: yourdfpy.URDF, node: str) -> np.ndarray:
    link, visual = visual_of(robot, node)
    origin = np.eye(4) if visual.origin is None else visual.origin
    return robot.get_transform(frame_to=link) @ origin


def material_rgba(robot: yourdfpy.URDF, visual) -> np.ndarray:
    if visual.material.color is not None:
        return visual.material.color.rgba
    return next(m.color.rgba for m in robot.robot.materials if m.name == visual.material.name)


@pytest.fixture(scope="module")
def static_page(tmp_path_factory, hand):
    path = tmp_path_factory.mktemp("static") / "hand.html"
    export_scene(hand, path, q=start_pose_clipped(hand))
    return path


def start_pose_clipped(hand):
    return np.clip(start_pose(hand), hand.lower, hand.upper)


# the page ---------------------------------------------------------------------------------------

def test_page_is_self_contained(static_page):
    text = static_page.read_text(encoding="utf-8")
    assert viewer_script_path().read_text(encoding="utf-8") in text  # meshcat's viewer, inlined as installed
    outside = text.replace(viewer_script_path().read_text(encoding="utf-8"), "")
    assert not re.search(r"\b(src|href)\s*=", outside)
    assert not re.search(r"fetch\(|XMLHttpRequest|WebSocket|https?://", outside)
    assert "default-src 'none'" in outside  # the browser refuses any network access (see the browser test)


def test_same_input_same_bytes(tmp_path, hand):
    first, second = export_scene(hand, tmp_path / "a.html"), export_scene(hand, tmp_path / "b.html")
    assert first.read_bytes() == second.read_bytes()
    assert first.stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# geometry -----------------------------------------------------------------------------------------

def test_visuals_match_an_independent_urdf_reading(static_page, hand):
    cmds = commands(static_page)
    robot = reference(Path(hand.urdf_path), hand, start_pose_clipped(hand))
    objects, transforms = by_type(cmds, "set_object"), by_type(cmds, "set_transform")
    nodes = [p for p in objects if p.startswith("/prosthand/")]
    assert len(nodes) == sum(len(link.visuals) for link in robot.link_map.values()) == 15
    for path in nodes:
        node = path.rsplit("/", 1)[1]
        _, visual = visual_of(robot, node)
        shown = objects[path]["object"]
        geometry, material = shown["geometries"][0], shown["materials"][0]
        intrinsic = np.array(shown["object"]["matrix"]).reshape(4, 4).T
        if visual.geometry.box is not None:
            assert geometry["type"] == "BoxGeometry"
            np.testing.assert_allclose([geometry["width"], geometry["height"], geometry["depth"]],
                                       visual.geometry.box.size, rtol=1e-6)
        else:
            cylinder = visual.geometry.cylinder
            assert geometry["type"] == "CylinderGeometry"
            np.testing.assert_allclose([geometry["radiusTop"], geometry["height"]],
                                       [cylinder.radius, cylinder.length], rtol=1e-6)
            # three.js cylinders run along y; the URDF's along z
            np.testing.assert_allclose(np.abs(intrinsic[:3, 1]), [0, 0, 1], atol=1e-12)
        rgba = material_rgba(robot, visual)
        assert material["color"] == sum(round(255 * c) << s for c, s in zip(rgba[:3], (16, 8, 0)))
        np.testing.assert_allclose(matrix(transforms[path]), visual_world(robot, node), atol=FLOAT32)


def test_default_hand_shows_the_paper_rod(static_page, tmp_path, pendulum):
    cmds = commands(static_page)
    rod = by_type(cmds, "set_object")["/objects/rod"]["object"]["geometries"][0]
    assert [rod["width"], rod["height"], rod["depth"]] == pytest.approx([0.010, 0.100, 0.010], rel=1e-6)
    np.testing.assert_allclose(matrix(by_type(cmds, "set_transform")["/objects/rod"])[:3, 3],
                               [0.040, 0.030, 0.060], atol=FLOAT32)
    other = commands(export_scene(pendulum, tmp_path / "pendulum.html"))
    assert not [p for p in by_type(other, "set_object") if p.startswith("/objects/")]


def test_objects_are_placed_as_given(tmp_path, pendulum):
    box = Box("crate", size=(0.1, 0.2, 0.3), centre=(0.5, -0.2, 0.1), rpy=(0.1, 0.2, 0.3), rgba=(1, 0, 0, 0.5))
    ball = Sphere("ball", radius=0.05, centre=(0.0, 0.3, -0.1))
    cmds = commands(export_scene(pendulum, tmp_path / "objects.html", objects=[box, ball]))
    objects, transforms = by_type(cmds, "set_object"), by_type(cmds, "set_transform")
    expected = np.eye(4)
    expected[:3, :3] = Rotation.from_euler("xyz", box.rpy).as_matrix()  # URDF rpy: fixed axes x, y, z
    expected[:3, 3] = box.centre
    np.testing.assert_allclose(matrix(transforms["/objects/crate"]), expected, atol=FLOAT32)
    material = objects["/objects/crate"]["object"]["materials"][0]
    assert material["color"] == 0xFF0000 and material["opacity"] == 0.5 and material["transparent"]
    assert objects["/objects/ball"]["object"]["geometries"][0]["radius"] == pytest.approx(0.05)
    np.testing.assert_allclose(matrix(transforms["/objects/ball"])[:3, 3], ball.centre, atol=FLOAT32)


def test_camera_frames_the_whole_scene(static_page, hand):
    """Every corner of every visual's bounding box (yourdfpy's placements) and of the rod lies
    inside the vertical field of view, up-down and left-right, and the scene is not tiny."""
    cmds = commands(static_page)
    robot = reference(Path(hand.urdf_path), hand, start_pose_clipped(hand))
    props = {(c["path"], c["property"]): c["value"] for c in cmds if c["type"] == "set_property"}
    camera = "/Cameras/default/rotated/<object>"
    to_root = lambda p: np.array([p[0], -p[2], p[1]])  # three.js (y up) to the root frame (z up)
    eye, target = to_root(props[(camera, "position")]), to_root(camera_target(static_page))
    half_view = math.tan(math.radians(props[(camera, "fov")]) / 2)
    points = [PAPER_ROD.corners()]
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    for path in (p for p in by_type(cmds, "set_object") if p.startswith("/prosthand/")):
        node = path.rsplit("/", 1)[1]
        _, visual = visual_of(robot, node)
        if visual.geometry.box is not None:
            half = np.array(visual.geometry.box.size) / 2
        else:
            half = np.array([visual.geometry.cylinder.radius] * 2 + [visual.geometry.cylinder.length / 2])
        world = visual_world(robot, node)
        points.append((signs * half) @ world[:3, :3].T + world[:3, 3])
    points = np.concatenate(points)
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0, 0, 1])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    depth = (points - eye) @ forward
    assert np.all(depth > props[(camera, "near")])
    spread = np.maximum(np.abs((points - eye) @ right), np.abs((points - eye) @ up)) / depth
    assert spread.max() <= half_view
    assert spread.max() >= 0.6 * half_view  # framed, not lost in the distance
    assert props[("/Grid", "visible")] is False


# meshes ---------------------------------------------------------------------------------------------

TETRA = np.array([[0.0, 0, 0], [0.01, 0, 0], [0, 0.02, 0], [0, 0, 0.03]])
FACES = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]


def write_meshes(folder: Path) -> None:
    with open(folder / "tetra.stl", "wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(FACES)))
        for face in FACES:
            f.write(struct.pack("<12fH", 0, 0, 0, *TETRA[list(face)].ravel(), 0))
    (folder / "tetra.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in TETRA)
                                      + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in FACES))
    (folder / "tetra.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 4\nproperty list uchar int vertex_indices\nend_header\n"
        + "".join(f"{x} {y} {z}\n" for x, y, z in TETRA) + "".join(f"3 {a} {b} {c}\n" for a, b, c in FACES))


MESH_URDF = """<robot name="meshy">
  <link name="base"><visual><geometry><mesh filename="tetra.stl" scale="2 1 1"/></geometry></visual></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <link name="arm">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.1 0 0"/><geometry><mesh filename="tetra.obj"/></geometry></visual>
    <visual><origin xyz="0.2 0 0"/><geometry><mesh filename="tetra.ply" scale="1 3 1"/></geometry></visual>
  </link>
</robot>
"""


@pytest.fixture
def mesh_urdf(tmp_path) -> Path:
    write_meshes(tmp_path)
    (tmp_path / "meshy.urdf").write_text(MESH_URDF)
    return tmp_path / "meshy.urdf"


def test_meshes_are_embedded_from_their_files(mesh_urdf, tmp_path):
    hand = prosthand.load_hand(mesh_urdf)
    cmds = commands(export_scene(hand, tmp_path / "meshy.html", q=[0.3]))
    objects = by_type(cmds, "set_object")
    stl = objects["/meshy/base_0"]["object"]
    assert stl["geometries"][0]["format"] == "stl"
    assert stl["geometries"][0]["data"].data == (tmp_path / "tetra.stl").read_bytes()
    np.testing.assert_allclose(np.array(stl["object"]["matrix"]).reshape(4, 4).T, np.diag([2, 1, 1, 1]))
    obj = objects["/meshy/arm_0"]["object"]["geometries"][0]
    assert obj["format"] == "obj" and obj["data"] == (tmp_path / "tetra.obj").read_text()
    # other formats: the triangles Pinocchio read, scaled, one vertex per face corner
    ply = objects["/meshy/arm_1"]["object"]["geometries"][0]
    position = np.frombuffer(ply["data"]["attributes"]["position"]["array"].data, dtype=np.float32).reshape(-1, 3).astype(float)
    expected = TETRA * [1, 3, 1]
    assert len(position) == 3 * len(FACES)
    assert {tuple(np.round(p, 6)) for p in position} == {tuple(np.round(p, 6)) for p in expected}
    for a, b, c in np.round(position.reshape(-1, 3, 3), 6):
        assert sorted(map(tuple, (a, b, c))) in [sorted(map(tuple, np.round(expected[list(f)], 6))) for f in FACES]
    transforms = by_type(cmds, "set_transform")
    rotation = Rotation.from_euler("z", 0.3).as_matrix()
    np.testing.assert_allclose(matrix(transforms["/meshy/arm_1"])[:3, 3], rotation @ [0.2, 0, 0], atol=FLOAT32)


def test_allegro_meshes_are_the_stl_files(tmp_path, allegro):
    cmds = commands(export_scene(allegro, tmp_path / "allegro.html"))
    meshes = {}
    for mesh in allegro.description.meshes:
        if mesh.kind == "visual":
            meshes.setdefault(mesh.link, []).append(mesh.path)
    shown = {p.rsplit("/", 1)[1]: o["object"]["geometries"][0] for p, o in by_type(cmds, "set_object").items()}
    assert len(shown) == sum(map(len, meshes.values())) == 21
    for node, geometry in shown.items():
        link, index = node.rsplit("_", 1)
        assert geometry["format"] == "stl"
        assert geometry["data"].data == meshes[link][int(index)].read_bytes()


def test_allegro_colours_follow_its_materials(tmp_path, allegro):
    cmds = commands(export_scene(allegro, tmp_path / "allegro.html"))
    colours = {p.rsplit("/", 1)[1]: o["object"]["materials"][0]["color"] for p, o in by_type(cmds, "set_object").items()}
    assert colours["palm_link_0"] == colours["link_1.0_0"] == 0x333333  # rgba 0.2 0.2 0.2 ('black')
    white = colours["link_3.0_tip_0"]  # 'white', rgba 0.9 (229.5 of 255: either neighbour is right)
    assert all(abs(((white >> shift) & 0xFF) - 229.5) <= 0.5 for shift in (16, 8, 0))


def test_missing_mesh_names_link_and_file(mesh_urdf, tmp_path):
    hand = prosthand.load_hand(mesh_urdf)
    (tmp_path / "tetra.obj").unlink()  # after load_hand, which refuses a missing mesh itself
    out = tmp_path / "out.html"
    with pytest.raises(URDFError, match=r"link 'arm'.*tetra\.obj.*missing") as info:
        export_scene(hand, out)
    assert str(tmp_path / "tetra.obj") in str(info.value)
    assert not out.exists()


def test_unreadable_mesh_names_link_and_file(mesh_urdf, tmp_path):
    hand = prosthand.load_hand(mesh_urdf)
    (tmp_path / "tetra.ply").write_bytes(b"\x00garbage" * 10)  # after load_hand, which refuses it itself
    with pytest.raises(URDFError, match=r"link 'arm'.*tetra\.ply"):
        export_scene(hand, tmp_path / "out.html")
    assert not (tmp_path / "out.html").exists()


# animation ------------------------------------------------------------------------------------------

def test_animation_keys_follow_the_trajectory(tmp_path, hand):
    t, q = closing_motion(hand, duration=2.05, samples=83)
    t = t + 1.5  # animation time 0 is t[0]
    fps = 30.0
    cmds = commands(export_scene(hand, tmp_path / "anim.html", trajectory=(t, q), fps=fps))
    (animation,) = [c for c in cmds if c["type"] == "set_animation"]
    assert animation["options"] == {"play": True, "repetitions": 1}
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    moving = [p for p in by_type(cmds, "set_object") if p.startswith("/prosthand/") and not p.endswith("palm_0")]
    assert sorted(clips) == sorted(moving) and len(moving) == 14  # the palm does not move
    expected_frames = np.append(np.arange(62), 2.05 * fps)  # every 1/30 s, then the last sample
    for path, clip in clips.items():
        assert clip["fps"] == fps
        tracks = {track["name"]: track for track in clip["tracks"]}
        for name in (".position", ".quaternion"):
            np.testing.assert_allclose([k["time"] for k in tracks[name]["keys"]], expected_frames, rtol=1e-6)
        for frame in (0, 31, 62):
            time = t[0] + expected_frames[frame] / fps
            robot = reference(Path(hand.urdf_path), hand, [np.interp(time, t, q[:, j]) for j in range(hand.nq)])
            world = visual_world(robot, path.rsplit("/", 1)[1])
            np.testing.assert_allclose(tracks[".position"]["keys"][frame]["value"], world[:3, 3], atol=FLOAT32)
            shown = Rotation.from_quat(tracks[".quaternion"]["keys"][frame]["value"]).as_matrix()  # x y z w
            np.testing.assert_allclose(shown, world[:3, :3], atol=1e-5)
    # before it plays, the scene shows the first sample
    robot = reference(Path(hand.urdf_path), hand, q[0])
    for path in moving:
        np.testing.assert_allclose(matrix(by_type(cmds, "set_transform")[path]),
                                   visual_world(robot, path.rsplit("/", 1)[1]), atol=FLOAT32)


def test_motion_outside_the_limits_is_shown_as_given(tmp_path, hand):
    t, q = closing_motion(hand)  # the little DIP goes to -1.85 deg, below its 0 deg limit
    little_dip = hand.joint_names.index("little_dip")
    assert q[-1, little_dip] < hand.lower[little_dip]
    cmds = commands(export_scene(hand, tmp_path / "anim.html", trajectory=(t, q)))
    (animation,) = [c for c in cmds if c["type"] == "set_animation"]
    clip = next(a["clip"] for a in animation["animations"] if a["path"].endswith("little_distal_0"))
    quaternion = next(tr for tr in clip["tracks"] if tr["name"] == ".quaternion")["keys"][-1]["value"]
    robot = reference(Path(hand.urdf_path), hand, q[-1])
    np.testing.assert_allclose(Rotation.from_quat(quaternion).as_matrix(),
                               visual_world(robot, "little_distal_0")[:3, :3], atol=1e-5)


def test_single_sample_trajectory_is_a_static_pose(tmp_path, hand):
    q = start_pose_clipped(hand)
    a = export_scene(hand, tmp_path / "a.html", trajectory=([3.0], [q]))
    b = export_scene(hand, tmp_path / "b.html", q=q)
    assert a.read_bytes() == b.read_bytes()


# no server, no socket ---------------------------------------------------------------------------------

def test_no_socket_and_no_process_in_a_fresh_interpreter(tmp_path):
    """An audit hook, installed before prosthand is imported, sees every socket, bind, connect and
    child process Python makes; /proc/self/fd then shows any socket made below Python (ZeroMQ)."""
    script = textwrap.dedent(f"""
        import json, os, sys
        seen = []
        WATCHED = ("socket.", "subprocess.Popen", "os.fork", "os.exec", "os.posix_spawn", "os.spawn", "os.system")
        sys.addaudithook(lambda event, args: seen.append(event) if event.startswith(WATCHED) else None)
        import numpy as np
        import prosthand
        from prosthand.visualization import export_scene
        hand = prosthand.load_hand()
        t = np.linspace(0, 1, 11)
        export_scene(hand, {str(tmp_path / 'scene.html')!r}, trajectory=(t, np.outer(t, np.full(hand.nq, 0.1))))
        sockets = [os.readlink(f"/proc/self/fd/{{fd}}") for fd in os.listdir("/proc/self/fd")
                   if os.path.exists(f"/proc/self/fd/{{fd}}") and os.readlink(f"/proc/self/fd/{{fd}}").startswith("socket:")]
        print(json.dumps({{"events": sorted(set(seen)), "sockets": sockets}}))
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report == {"events": [], "sockets": []}
    assert (tmp_path / "scene.html").stat().st_size > 100_000


def test_no_meshcat_server_in_process(tmp_path, hand, monkeypatch):
    import socket

    import meshcat

    def refuse(*args, **kwargs):
        raise AssertionError("the export must not open a socket, a process or a meshcat server")

    for name in ("bind", "listen", "connect"):
        monkeypatch.setattr(socket.socket, name, refuse)
    monkeypatch.setattr(subprocess.Popen, "__init__", refuse)
    monkeypatch.setattr(meshcat.Visualizer, "__init__", refuse)
    assert export_scene(hand, tmp_path / "hand.html").is_file()


# bad input --------------------------------------------------------------------------------------------

def test_q_outside_limits_names_joint_value_and_limits(tmp_path, hand):
    q = start_pose(hand)  # little_dip = -1.85 deg < 0
    with pytest.raises(InputError, match=r"little_dip' = -1\.85 deg is outside its limits \[0\.0, 80\.0\] deg"):
        export_scene(hand, tmp_path / "x.html", q=q)
    assert not (tmp_path / "x.html").exists()
    q = start_pose_clipped(hand)
    q[hand.joint_names.index("thumb_mcp")] = hand.upper[hand.joint_names.index("thumb_mcp")] + 1e-12  # round-off
    assert export_scene(hand, tmp_path / "x.html", q=q).is_file()


@pytest.mark.parametrize("kwargs, message", [
    ({"q": np.zeros(13)}, r"q: expected shape \(14,\)"),
    ({"q": [math.nan] * 14}, "q: entry 0 is nan"),
    ({"q": np.zeros(14), "trajectory": ([0.0], [np.zeros(14)])}, "not both"),
    ({"trajectory": np.zeros(3)}, r"pair \(t, q\)"),
    ({"trajectory": ([0.0, 1.0], np.zeros((2, 13)))}, r"q must have shape \(2, 14\)"),
    ({"trajectory": ([[0.0, 1.0]], np.zeros((2, 14)))}, r"t must have shape \(N,\)"),
    ({"trajectory": ([0.0, math.inf], np.zeros((2, 14)))}, "finite"),
    ({"trajectory": ([0.0, 1.0, 1.0], np.zeros((3, 14)))}, r"increase strictly: t\[1\] = 1 s, t\[2\] = 1 s"),
    ({"trajectory": ([0.0, 20000.0], np.zeros((2, 14)))}, "600001 frames; at most 20000"),
    ({"fps": 0.0}, r"fps: 0.0 frames per second"),
    ({"fps": math.nan}, "fps"),
    ({"fps": "fast"}, "fps"),
    ({"objects": [PAPER_ROD, PAPER_ROD]}, "two objects are named 'rod'"),
    ({"objects": ["rod"]}, "expected Box or Sphere"),
    ({"objects": 3}, "sequence of Box or Sphere"),
])
def test_bad_arguments(tmp_path, hand, kwargs, message):
    out = tmp_path / "x.html"
    with pytest.raises(InputError, match=message):
        export_scene(hand, out, **kwargs)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("make, message", [
    (lambda: Box("a/b", (1, 1, 1), (0, 0, 0)), "without '/'"),
    (lambda: Box("b", (1, 0, 1), (0, 0, 0)), "edge lengths > 0"),
    (lambda: Box("b", (1, 1), (0, 0, 0)), "3 finite numbers"),
    (lambda: Box("b", (1, 1, 1), (0, math.nan, 0)), "3 finite numbers"),
    (lambda: Box("b", (1, 1, 1), (0, 0, 0), rgba=(1, 1, 1, 2)), r"in \[0, 1\]"),
    (lambda: Sphere("s", -1.0, (0, 0, 0)), "radius > 0"),
    (lambda: Sphere("", 1.0, (0, 0, 0)), "non-empty"),
])
def test_bad_objects(make, message):
    with pytest.raises(InputError, match=message):
        make()


def test_default_pose_is_moved_into_limits_for_display(tmp_path, allegro):
    inside = np.clip(np.zeros(allegro.nq), allegro.lower, allegro.upper)
    assert np.any(inside != 0)  # the Allegro thumb's first joint starts at 0.263 rad
    a = export_scene(allegro, tmp_path / "a.html")
    b = export_scene(allegro, tmp_path / "b.html", q=inside)
    assert a.read_bytes() == b.read_bytes()
    with pytest.raises(InputError, match="joint_12.0"):
        export_scene(allegro, tmp_path / "c.html", q=np.zeros(allegro.nq))


def test_sub_model_is_refused(tmp_path, hand):
    with pytest.raises(InputError, match="sub-model"):
        export_scene(hand.digit("thumb"), tmp_path / "x.html")


@pytest.mark.parametrize("where", ["missing_folder", "folder_is_a_file", "is_a_folder"])
def test_unwritable_output(tmp_path, hand, where):
    (tmp_path / "file").write_text("x")
    (tmp_path / "folder").mkdir()
    target = {"missing_folder": tmp_path / "nope" / "x.html", "folder_is_a_file": tmp_path / "file" / "x.html",
              "is_a_folder": tmp_path / "folder"}[where]
    with pytest.raises(OutputError, match=re.escape(str(target))):
        export_scene(hand, target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "folder"]
    assert list((tmp_path / "folder").iterdir()) == []


def test_interrupted_write_leaves_the_old_file(tmp_path, hand, monkeypatch):
    out = tmp_path / "hand.html"
    out.write_text("old")
    with pytest.raises(InputError):
        export_scene(hand, out, q=np.full(hand.nq, 10.0))
    assert out.read_text() == "old"

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr("prosthand._files.os.replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        export_scene(hand, out)
    assert out.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["hand.html"]
    monkeypatch.undo()
    export_scene(hand, out)
    assert out.stat().st_size > 100_000


# command line -----------------------------------------------------------------------------------------

def save_results(path: Path, t, q, names, urdf="", **extra) -> Path:
    np.savez(path, t=t, q=q, joint_names=np.array(names), urdf=np.array(urdf), **extra)
    return path


def test_cli_writes_the_same_file_as_the_api(tmp_path, hand, capsys):
    assert main(["scene", "--out", str(tmp_path / "cli.html")]) == 0
    out = capsys.readouterr().out
    assert re.search(rf"wrote {re.escape(str(tmp_path / 'cli.html'))} \(\d+\.\d\d MB, \d+ bytes\) in \d+\.\d\d s", out)
    assert (tmp_path / "cli.html").read_bytes() == export_scene(hand, tmp_path / "api.html").read_bytes()


def test_cli_q_is_in_degrees(tmp_path, hand):
    degrees = np.degrees(start_pose_clipped(hand))
    assert main(["scene", "--q", *map(str, degrees), "--out", str(tmp_path / "cli.html")]) == 0
    api = export_scene(hand, tmp_path / "api.html", q=np.radians(degrees))
    assert (tmp_path / "cli.html").read_bytes() == api.read_bytes()


def test_cli_from_results(tmp_path, hand, capsys):
    t, q = closing_motion(hand)
    results = save_results(tmp_path / "results.npz", t, q, hand.joint_names)
    assert main(["scene", "--from", str(results), "--out", str(tmp_path / "cli.html")]) == 0
    assert "note: little_dip leaves its limits [0.0, 80.0] deg (from -1.85 to 0.00 deg)" in capsys.readouterr().out
    api = export_scene(hand, tmp_path / "api.html", trajectory=(t, q))
    assert (tmp_path / "cli.html").read_bytes() == api.read_bytes()


def test_cli_from_results_uses_their_urdf(tmp_path, pendulum):
    t = np.linspace(0, 1, 5)
    q = np.outer(t, [0.3, -0.2])
    results = save_results(tmp_path / "results.npz", t, q, pendulum.joint_names, urdf=str(DOUBLE_PENDULUM))
    assert main(["scene", "--from", str(results), "--out", str(tmp_path / "cli.html")]) == 0
    api = export_scene(pendulum, tmp_path / "api.html", trajectory=(t, q))
    assert (tmp_path / "cli.html").read_bytes() == api.read_bytes()


def _bad_results(tmp_path: Path, hand, case: str) -> Path:
    t, q = closing_motion(hand, samples=5)
    path = tmp_path / "results.npz"
    if case == "not_a_zip":
        path.write_text("t,q\n0,0\n")
    elif case == "truncated":
        save_results(path, t, q, hand.joint_names)
        path.write_bytes(path.read_bytes()[:200])
    elif case == "missing_key":
        np.savez(path, t=t, joint_names=np.array(hand.joint_names))
    elif case == "pickled_names":
        save_results(path, t, q, np.array(hand.joint_names, dtype=object))
    elif case == "other_joints":
        save_results(path, t, q, [n.replace("thumb", "pollex") for n in hand.joint_names])
    elif case == "fewer_joints":
        save_results(path, t, q[:, :2], hand.joint_names[:2])
    elif case == "q_shape":
        save_results(path, t, q[:-1], hand.joint_names)
    elif case == "t_decreasing":
        save_results(path, t[::-1], q, hand.joint_names)
    elif case == "urdf_gone":
        save_results(path, t, q, hand.joint_names, urdf=str(tmp_path / "gone.urdf"))
    return path


@pytest.mark.parametrize("case, message", [
    ("not_a_zip", "is not an .npz file"),
    ("truncated", "is not a readable .npz"),
    ("missing_key", r"lacks the key\(s\) q"),
    ("pickled_names", "Object arrays cannot be loaded"),
    ("other_joints", "joint 12 is 'pollex_mcp' but the hand .* has 'thumb_mcp'"),
    ("fewer_joints", "has 2 joints, the hand .* has 14"),
    ("q_shape", r"q \(N, 14\)"),
    ("t_decreasing", "t must increase strictly"),
    ("urdf_gone", "gone.urdf, which is not a file here; give --urdf"),
])
def test_cli_bad_results(tmp_path, hand, capsys, case, message):
    results = _bad_results(tmp_path, hand, case)
    out = tmp_path / "scene.html"
    assert main(["scene", "--from", str(results), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"prosthand scene: error: {results}:")
    assert re.search(message, err)
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["results.npz"]


@pytest.mark.parametrize("args, message", [
    (["--q", "1", "2"], "--q: got 2 value.*expected 14, one per joint in this order: index_mcp"),
    (["--q", *["0"] * 13, "5"], r"thumb_ip' = 5 deg is outside its limits \[-80.0, 0.0\] deg"),
    (["--out", "/proc/no/such/folder/x.html"], "does not exist"),
])
def test_cli_bad_input(tmp_path, capsys, args, message):
    out = [] if "--out" in args else ["--out", str(tmp_path / "x.html")]
    assert main(["scene", *args, *out]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(message, err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, message", [
    (["--q", *["0"] * 13, "nan"], "argument --q: expected a decimal number"),
    (["--fps", "0", "--q", *["0"] * 14], "argument --fps: expected a positive number"),
])
def test_cli_numbers_are_checked_by_the_parser(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as info:
        main(["scene", *args, "--out", str(tmp_path / "x.html")])
    assert info.value.code == 2 and message in capsys.readouterr().err and list(tmp_path.iterdir()) == []


def test_cli_q_and_from_exclude_each_other(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["scene", "--q", "0", "--from", "x.npz"])
    assert info.value.code == 2 and "not allowed with" in capsys.readouterr().err


def test_cli_missing_mesh(mesh_urdf, tmp_path, capsys):
    (tmp_path / "tetra.stl").unlink()
    assert main(["scene", "--urdf", str(mesh_urdf), "--out", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err
    assert "link 'base'" in err and str(tmp_path / "tetra.stl") in err
    assert not (tmp_path / "x.html").exists()


def test_robot_named_like_a_meshcat_node_is_renamed(tmp_path, mesh_urdf):
    (tmp_path / "grid.urdf").write_text(MESH_URDF.replace('name="meshy"', 'name="Grid"'))
    cmds = commands(export_scene(prosthand.load_hand(tmp_path / "grid.urdf"), tmp_path / "grid.html"))
    assert {p.split("/")[1] for p in by_type(cmds, "set_object")} == {"Grid_robot"}
    assert by_type(cmds, "set_property")["/Grid"]["value"] is False  # meshcat's grid, still hidden


def test_c_packed_messages_are_meshcats_own_bytes(hand):
    """The scene's messages, packed by the msgpack library's C encoder, equal byte for byte what meshcat's
    own umsgpack packing gives (geometry with typed arrays, transforms, and an animation)."""
    from prosthand.visualization.meshcat_scene import load_visuals, pack, scene_commands

    visuals = load_visuals(hand)
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.5, 0.5, (7, hand.nv))
    commands, _ = scene_commands(hand, visuals, q, np.arange(7), (PAPER_ROD,), 30.0)
    fast, reference = pack(commands), pack(commands, reference=True)
    assert len(fast) == len(reference) == len(commands)
    assert [umsgpack.unpackb(m) == umsgpack.unpackb(r) for m, r in zip(fast, reference)] == [True] * len(fast)
    assert fast == reference
