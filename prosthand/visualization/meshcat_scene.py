"""The hand, its motion, the objects and the camera as meshcat commands, built without a server.

meshcat's ``Visualizer()`` starts a server (ZeroMQ plus an HTTP/WebSocket side listening on
all interfaces). This module never creates one: it builds meshcat's command objects
(:mod:`meshcat.geometry`, :mod:`meshcat.commands`, :mod:`meshcat.animation`) and lowers them
to msgpack bytes, which a static page replays (:mod:`prosthand.visualization.page`).

The visual geometry is the URDF's, as Pinocchio reads it
(``pin.buildGeomFromUrdfString(..., VISUAL)``): boxes, cylinders, spheres and meshes with their
URDF material colours (Pinocchio's light grey where the URDF gives none). STL and OBJ files
are embedded as they are (meshcat's own loaders parse them in the browser); any other mesh
format Pinocchio can read (e.g. DAE) is embedded as the triangles Pinocchio loaded, so that
nothing the page shows refers to another file.

Scene tree: ``/<robot>/<geometry>`` for the hand (one node per Pinocchio geometry object,
placed in the root frame), ``/objects/<name>`` for the objects. Element uuids are derived
from the node paths, so the same input gives the same bytes (and leaks no host address, as
meshcat's default ``uuid1`` would).
"""

from __future__ import annotations

import math
import uuid
from dataclasses import dataclass
from pathlib import Path

import meshcat.geometry as mg
import msgpack
import numpy as np
import pinocchio as pin
import umsgpack
from meshcat.animation import Animation, AnimationClip, AnimationTrack
from meshcat.commands import SetAnimation, SetObject, SetProperty, SetTransform
from meshcat.path import Path as TreePath

from ..errors import InputError, URDFError
from ..model import Hand
from .objects import CORNER_SIGNS, Box, SceneObject

__all__ = ["HandVisuals", "load_visuals", "scene_commands", "pack", "CAMERA_FOV_DEG", "CAMERA_DIRECTION"]

CAMERA_FOV_DEG = 40.0  # vertical field of view; narrower than meshcat's 75 deg: less distortion
# From the camera's target toward the camera, in the root frame: in front of the palm (-Y),
# above it and a little behind the knuckles, so that +X runs to the right and +Z up, the
# fingers (whose planes are parallel to XZ) are seen curling in near profile, and the thumb's
# side of the rod, which faces -X, is in view.
CAMERA_DIRECTION = (-0.3, -1.0, 0.5)
CAMERA_MARGIN = 1.05  # camera distance over the one at which the bounding box just fits
_UUID_NAMESPACE = uuid.UUID("6f1f6d1e-3c1b-4e0f-9a57-2f1c0de5ce4e")  # fixed: reproducible files


class _Placed(mg.Mesh):
    """A meshcat mesh object whose own matrix is `intrinsic` (4, 4).

    meshcat writes ``Geometry.intrinsic_transform()`` row-major while three.js reads object
    matrices column-major; this class writes it column-major, as meshcat's ``SetTransform`` does.
    """

    def __init__(self, geometry: mg.Geometry, material: mg.Material, intrinsic: np.ndarray) -> None:
        super().__init__(geometry, material)
        self.intrinsic = intrinsic

    def lower(self) -> dict:
        data = super().lower()
        data["object"]["matrix"] = self.intrinsic.T.flatten().tolist()
        return data


@dataclass(frozen=True)
class HandVisuals:
    """The hand's visual geometry, one entry per Pinocchio geometry object.

    Attributes:
        paths: Scene-tree path of each visual.
        objects: The meshcat object of each (geometry, material, intrinsic matrix).
        joints: Index (in ``hand.model``) of the joint each visual moves with (0: fixed).
        placements: (V, 4, 4) placement of each visual in its joint's frame, m.
        corners: (V, 8, 3) corners of each visual's bounding box in its own frame, m.
    """

    paths: tuple[str, ...]
    objects: tuple[_Placed, ...]
    joints: tuple[int, ...]
    placements: np.ndarray
    corners: np.ndarray


# Top-level nodes of meshcat's own scene, and ours for the objects: a robot of that name is renamed.
_RESERVED = {"Background", "Lights", "Grid", "Axes", "Cameras", "Animations", "objects"}


def _tree_name(name: str) -> str:
    return name.replace("/", "_") or "_"


def _uuid(*parts: str) -> str:
    return str(uuid.uuid5(_UUID_NAMESPACE, "\0".join(parts)))


def _colour(rgba) -> mg.MeshPhongMaterial:
    red, green, blue = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgba[:3])
    return mg.MeshPhongMaterial(color=(red << 16) | (green << 8) | blue, opacity=float(rgba[3]))


def _geometry_model(hand: Hand) -> pin.GeometryModel:
    return hand.geometry_model("visual")


def _mesh_geometry(obj: pin.GeometryObject, link: str, urdf: str) -> tuple[mg.Geometry, np.ndarray]:
    """The meshcat geometry of a mesh and its intrinsic (scale) matrix."""
    suffix = Path(obj.meshPath).suffix.lower()
    if suffix in (".stl", ".obj"):
        try:
            geometry = (mg.StlMeshGeometry if suffix == ".stl" else mg.ObjMeshGeometry).from_file(obj.meshPath)
        except (OSError, UnicodeDecodeError) as exc:
            raise URDFError(urdf, f"visual mesh {obj.meshPath} cannot be read ({exc})",
                            element=f"link '{link}'", value=obj.meshPath) from None
        return geometry, np.diag([*obj.meshScale, 1.0])
    # Pinocchio's triangles, scale applied; one vertex per corner so that the browser's normals
    # are per face (a mesh file's hard edges stay hard).
    bvh = obj.geometry
    vertices = np.asarray(bvh.vertices(), dtype=float)
    faces = np.array([[t[0], t[1], t[2]] for t in (bvh.tri_indices(i) for i in range(bvh.num_tris))],
                     dtype=np.uint32).reshape(-1, 3)
    corners = vertices[faces].reshape(-1, 3)
    return mg.TriangularMeshGeometry(corners, np.arange(len(corners), dtype=np.uint32).reshape(-1, 3)), np.eye(4)


def _shape(obj: pin.GeometryObject, link: str, urdf: str) -> tuple[mg.Geometry, np.ndarray, np.ndarray]:
    """meshcat geometry, intrinsic matrix (4, 4) and bounding-box corners (8, 3) of a visual."""
    geom = obj.geometry
    if isinstance(geom, pin.coal.Box):
        half = np.array(geom.halfSide)
        return mg.Box((2.0 * half).tolist()), np.eye(4), CORNER_SIGNS * half
    if isinstance(geom, pin.coal.Cylinder):
        # three.js cylinders run along their y axis, URDF cylinders along z: rotate y onto z.
        turn = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])
        half = np.array([geom.radius, geom.radius, geom.halfLength])
        return mg.Cylinder(2.0 * geom.halfLength, geom.radius), turn, CORNER_SIGNS * half
    if isinstance(geom, pin.coal.Sphere):
        return mg.Sphere(geom.radius), np.eye(4), CORNER_SIGNS * geom.radius
    if isinstance(geom, pin.coal.BVHModelBase) and obj.meshPath:
        geometry, intrinsic = _mesh_geometry(obj, link, urdf)
        geom.computeLocalAABB()
        low, high = np.array(geom.aabb_local.min_), np.array(geom.aabb_local.max_)
        return geometry, intrinsic, np.where(CORNER_SIGNS < 0, low, high)
    raise URDFError(urdf, f"visual geometry {type(geom).__name__} cannot be shown", element=f"link '{link}'")


def load_visuals(hand: Hand) -> HandVisuals:
    """The visual geometry of `hand`'s URDF, ready for meshcat.

    Raises:
        URDFError: A visual mesh is missing, unreadable or unparsable (naming the link and file).
        InputError: `hand` is a sub-model (:meth:`Hand.digit`) whose joints differ from its URDF's.
    """
    model = _geometry_model(hand)
    robot = _tree_name(hand.description.name)
    robot = f"{robot}_robot" if robot in _RESERVED else robot
    paths, objects, joints, placements, corners, used = [], [], [], [], [], set()
    for obj in model.geometryObjects:
        link = hand.model.frames[obj.parentFrame].name
        geometry, intrinsic, box = _shape(obj, link, hand.urdf_path)
        path = f"/{robot}/{_tree_name(obj.name)}"
        while path in used:  # names differing only by '/' must not share a node
            path += "_"
        used.add(path)
        material = _colour(obj.meshColor)
        shown = _Placed(geometry, material, intrinsic)
        shown.uuid, geometry.uuid, material.uuid = _uuid(path), _uuid(path, "geometry"), _uuid(path, "material")
        paths.append(path)
        objects.append(shown)
        joints.append(int(obj.parentJoint))
        placements.append(obj.placement.homogeneous)
        corners.append(box)
    return HandVisuals(tuple(paths), tuple(objects), tuple(joints),
                       np.array(placements).reshape(-1, 4, 4), np.array(corners).reshape(-1, 8, 3))


def world_placements(hand: Hand, visuals: HandVisuals, configurations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of the (F, nq) configurations, rad.

    Returns:
        (F, V, 4, 4) placement of every visual in the root frame, m, and (F * njoints, 3) the
        joint origins, m (which bound the scene even where a URDF has no visuals).
    """
    data = hand.model.createData()
    joint_poses = np.empty((len(configurations), hand.model.njoints, 4, 4))
    for f, q in enumerate(configurations):
        pin.forwardKinematics(hand.model, data, q)
        joint_poses[f] = [pose.homogeneous for pose in data.oMi]
    poses = joint_poses[:, list(visuals.joints)] @ visuals.placements  # (F, V, 4, 4): one batched product
    return poses, joint_poses[:, :, :3, 3].reshape(-1, 3)


def _tree(path: str) -> TreePath:
    return TreePath(tuple(path.strip("/").split("/")))


def _object_node(item: SceneObject) -> tuple[TreePath, _Placed]:
    path = f"/objects/{item.name}"
    geometry = mg.Box(list(item.size)) if isinstance(item, Box) else mg.Sphere(item.radius)
    material = _colour(item.rgba)
    shown = _Placed(geometry, material, np.eye(4))
    shown.uuid, geometry.uuid, material.uuid = _uuid(path), _uuid(path, "geometry"), _uuid(path, "material")
    return _tree(path), shown


def _three_js(point: np.ndarray) -> list[float]:
    """A root-frame point in three.js world coordinates (meshcat turns its z-up scene to y-up)."""
    return [float(point[0]), float(point[2]), float(-point[1])]


def _camera(points: np.ndarray) -> tuple[list, list[float]]:
    """Commands that aim meshcat's default camera at the bounding box of `points` (P, 3), m,
    and fit it in view, and the camera target in three.js coordinates (the page sets the orbit
    controls' target: this meshcat version has no command for it)."""
    low, high = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (low + high)
    back = np.array(CAMERA_DIRECTION) / np.linalg.norm(CAMERA_DIRECTION)  # from the target to the camera
    right = np.cross((0.0, 0.0, 1.0), back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    corners = np.where(CORNER_SIGNS < 0, low, high) - centre
    # Each corner must lie within the vertical field of view both up-down and left-right (so a
    # window at least as wide as high shows everything): distance >= depth + extent / tan(fov/2).
    half_view = math.tan(math.radians(CAMERA_FOV_DEG) / 2.0)
    extent = np.maximum(np.abs(corners @ right), np.abs(corners @ up))
    distance = max(float(np.max(corners @ back + extent / half_view)), 1e-3) * CAMERA_MARGIN
    # /Cameras/default stays at the identity, where the camera's parent frame is three.js's world.
    camera = TreePath(("Cameras", "default", "rotated", "<object>"))
    size = float(np.max(high - low))
    axes = np.diag([0.25 * size / 0.5] * 3 + [1.0])  # meshcat's axes are 0.5 m long; a quarter of the scene
    commands = [SetProperty("position", _three_js(centre + distance * back), camera),
                SetProperty("fov", CAMERA_FOV_DEG, camera),
                SetProperty("near", distance / 100.0, camera),
                SetProperty("far", distance * 100.0, camera),
                SetProperty("visible", False, TreePath(("Grid",))),  # a 20 m floor grid, out of scale here
                SetTransform(axes, TreePath(("Axes",)))]
    return commands, _three_js(centre)


def _animation(paths: tuple[str, ...], poses: np.ndarray, frame_numbers: np.ndarray, moving: list[int],
               fps: float) -> Animation:
    """meshcat animation of the visuals `moving`, poses (F, V, 4, 4) at frame numbers (F,)."""
    animation = Animation(default_framerate=fps)
    for v in moving:
        animation.clips[_tree(paths[v])] = _clip(poses[:, v], frame_numbers, fps)
    return animation


def _clip(poses: np.ndarray, frame_numbers: np.ndarray, fps: float) -> AnimationClip:
    """The animation clip of one node whose placements (F, 4, 4) are keyed at frame numbers (F,)."""
    frames = frame_numbers.tolist()
    quaternions = [pin.Quaternion(rotation).coeffs().tolist() for rotation in poses[:, :3, :3]]  # x y z w
    tracks = {"position": AnimationTrack("position", "vector3", frames, poses[:, :3, 3].tolist()),
              "quaternion": AnimationTrack("quaternion", "quaternion", frames, quaternions)}
    return AnimationClip(tracks, fps=fps)


def scene_commands(hand: Hand, visuals: HandVisuals, configurations: np.ndarray, frame_numbers: np.ndarray | None,
                   objects: tuple[SceneObject, ...], fps: float, *,
                   object_poses: dict[str, np.ndarray] | None = None) -> tuple[list, list[float]]:
    """All meshcat commands of a scene.

    Args:
        hand: The hand.
        visuals: Its visual geometry (:func:`load_visuals`).
        configurations: (F, nq) joint positions to show, rad (F = 1 for a static pose).
        frame_numbers: (F,) animation frame of each configuration (time in s times `fps`), or
            ``None`` for a static pose.
        objects: The objects (at their own placement when not moving).
        fps: Animation frames per second, 1/s.
        object_poses: Object name -> (F, 4, 4) its placement at each frame (a moving object, e.g. a
            grasped rod); only with `frame_numbers`.

    Returns:
        meshcat command objects, in the order the viewer must apply them, and the camera's
        orbit target (3,) in three.js coordinates.
    """
    poses, origins = world_placements(hand, visuals, configurations)
    commands: list = []
    for v, (path, shown) in enumerate(zip(visuals.paths, visuals.objects)):
        commands += [SetObject(shown, path=_tree(path)), SetTransform(poses[0, v], _tree(path))]
    corners = (np.einsum("fvij,vkj->fvki", poses[:, :, :3, :3], visuals.corners)
               + poses[:, :, None, :3, 3])  # (F, V, 8, 3) in the root frame
    points = [corners.reshape(-1, 3), origins]
    for item in objects:
        tree_path, shown = _object_node(item)
        commands += [SetObject(shown, path=tree_path), SetTransform(item.placement(), tree_path)]
        points.append(item.corners())
    points = np.concatenate(points)
    camera, target = _camera(points)
    commands += camera
    if frame_numbers is not None:
        moving = [v for v, joint in enumerate(visuals.joints) if joint != 0]
        animation = _animation(visuals.paths, poses, frame_numbers, moving, fps)
        for name, placements in (object_poses or {}).items():
            animation.clips[_tree(f"/objects/{name}")] = _clip(placements, frame_numbers, fps)
        commands.append(SetAnimation(animation, play=True, repetitions=1))
    return commands, target


def _ext(value: object) -> msgpack.ExtType:
    """meshcat's typed arrays (``umsgpack.Ext``) as the msgpack library's extension type."""
    if isinstance(value, umsgpack.Ext):
        return msgpack.ExtType(value.type, value.data)
    raise TypeError(f"cannot pack {type(value).__name__} into a meshcat message")


def pack(commands: list, *, reference: bool = False) -> list[bytes]:
    """Each command lowered to meshcat's msgpack message, as ``Visualizer`` would send it.

    Single-precision floats: three.js keeps float32 anyway, and the files are a third smaller. The
    messages are packed by the ``msgpack`` library's C encoder (the animation is tens of thousands of
    small maps: meshcat's pure-Python ``umsgpack`` took most of a scene's export time); with
    `reference`, by ``umsgpack`` as meshcat itself packs them (the same bytes: a test compares them).
    """
    if reference:
        return [umsgpack.packb(command.lower(), force_float_precision="single") for command in commands]
    return [msgpack.packb(command.lower(), use_single_float=True, use_bin_type=True, default=_ext)
            for command in commands]
