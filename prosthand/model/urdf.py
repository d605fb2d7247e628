"""Read and validate a URDF before anything reaches Pinocchio.

Pinocchio's URDF parser accepts non-physical models silently (a negative mass,
an indefinite inertia, a mass of ``nan``, a kinematic cycle whose subtree it
drops). prosthand therefore reads the file itself, with the standard library's
XML parser, and refuses anything that is not a fixed-base tree of revolute,
prismatic and fixed joints with physical inertias. Every refusal is a
:class:`~prosthand.errors.URDFError` naming the file, the element and the value.

What is refused, and why:

* unreadable files, files over :data:`MAX_BYTES`, malformed XML, a root element
  other than ``<robot>``;
* any ``<!DOCTYPE``/``<!ENTITY`` (entity expansion is a denial-of-service vector
  and URDF never needs it);
* missing or duplicate link and joint names, joints naming links that do not
  exist, a link that is the child of two joints, several root links, no root
  link (a cycle), links not reachable from the root, more than
  :data:`MAX_LINKS` links;
* ``continuous``, ``floating`` and ``planar`` joints (Pinocchio gives a
  continuous joint two configuration coordinates, ``cos`` and ``sin``, so q would
  no longer be a vector of angles; write ``revolute`` with explicit limits
  instead), mimic joints, revolute/prismatic joints without a complete
  ``<limit lower upper effort velocity>``, or with lower > upper, a zero axis;
* non-finite or unparsable numbers, vectors of the wrong length;
* a mass < 0, a mass of 0 with a non-zero inertia, an inertia that is not
  symmetric positive definite or whose principal moments break the triangle
  inequality (with ``lenient_inertia=True`` the triangle inequality only warns,
  :class:`~prosthand.errors.URDFWarning`: such bodies are not rigid bodies, but
  their mass matrix stays positive definite, and some published URDFs, the
  Allegro hand's fingertips among them, have them), a movable joint that moves no mass (the mass matrix would be
  singular). An ``<inertial>`` whose mass and inertia are all zero is read as no
  inertial (a massless frame link), as ROS tools do;
* mesh filenames that leave the URDF's folder (relative or ``file://`` paths) or
  their package (``package://``), and any network URL.
"""

from __future__ import annotations

import math
import os
import re
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import URDFError, URDFWarning

__all__ = ["URDFDescription", "LinkSpec", "JointSpec", "read_urdf", "parse_urdf", "MAX_BYTES", "MAX_LINKS"]

MAX_BYTES = 10_000_000  # larger URDFs are refused before parsing (keeps validation well under 2 s)
MAX_LINKS = 1000  # more links are refused (Pinocchio's parser recurses once per link)
MOVABLE = ("revolute", "prismatic")
_REL_TOL = 1e-12  # relative tolerance of the inertia checks


@dataclass(frozen=True)
class MeshSpec:
    """A mesh named by a visual or collision element.

    Attributes:
        link: The owning link's name.
        filename: The filename as written in the URDF.
        path: The resolved absolute path (it may not exist; checked when geometry is built).
        kind: ``"visual"`` or ``"collision"``.
    """

    link: str
    filename: str
    path: Path
    kind: str


@dataclass(frozen=True)
class LinkSpec:
    """A URDF link. ``mass`` is 0 and ``inertia`` all zeros for a massless link.

    Attributes:
        name: Link name.
        mass: kg.
        com: (3,) centre of mass in the link frame, m.
        inertia: (3, 3) inertia about the centre of mass in the link frame's axes, kg m^2.
        com_rotation: (3, 3) rotation of the inertial frame in the link frame.
    """

    name: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    com_rotation: np.ndarray


@dataclass(frozen=True)
class JointSpec:
    """A URDF joint.

    Attributes:
        name, type, parent, child: As in the URDF.
        xyz, rpy: (3,) origin of the child frame in the parent frame, m and rad.
        axis: (3,) unit axis in the joint frame (zeros for fixed joints).
        lower, upper: Position limits, rad or m (``nan`` for fixed joints).
        effort: N m or N. velocity: rad/s or m/s.
    """

    name: str
    type: str
    parent: str
    child: str
    xyz: np.ndarray
    rpy: np.ndarray
    axis: np.ndarray
    lower: float = math.nan
    upper: float = math.nan
    effort: float = math.nan
    velocity: float = math.nan


@dataclass(frozen=True)
class URDFDescription:
    """A validated URDF: its text, links and joints, and the root link.

    Attributes:
        path: The file, or ``"<string>"``.
        xml: The URDF text with mesh filenames replaced by absolute paths.
        name: The robot's name.
        links: Link name to :class:`LinkSpec`, in file order.
        joints: Joint name to :class:`JointSpec`, in file order.
        root: The root link's name.
        meshes: Every mesh filename with its resolved path.
    """

    path: str
    xml: str
    name: str
    links: dict[str, LinkSpec]
    joints: dict[str, JointSpec]
    root: str
    meshes: tuple[MeshSpec, ...] = field(default=())

    def children(self, link: str) -> list[JointSpec]:
        """The joints whose parent is `link`, in file order."""
        return [j for j in self.joints.values() if j.parent == link]


def read_urdf(path: str | os.PathLike[str], *, lenient_inertia: bool = False) -> URDFDescription:
    """Read and validate the URDF file at `path` (`lenient_inertia`: see the module docstring).

    Raises:
        URDFError: The file cannot be read or is not a valid fixed-base URDF.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if not p.is_file():
            raise URDFError(str(p), "not a regular file")
        if size > MAX_BYTES:
            raise URDFError(str(p), f"file is {size} bytes; URDFs over {MAX_BYTES} bytes are refused")
        data = p.read_bytes()
    except OSError as exc:
        raise URDFError(str(p), f"cannot read the file ({exc.strerror or exc})") from None
    return parse_urdf(data, path=str(p), base_dir=p.resolve().parent, lenient_inertia=lenient_inertia)


def parse_urdf(data: bytes | str, *, path: str = "<string>", base_dir: Path | None = None,
               lenient_inertia: bool = False) -> URDFDescription:
    """Validate URDF text. Relative mesh paths resolve against `base_dir` (default: cwd).

    Raises:
        URDFError: As listed in the module docstring.
    """
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    if len(raw) > MAX_BYTES:
        raise URDFError(path, f"text is {len(raw)} bytes; URDFs over {MAX_BYTES} bytes are refused")
    if re.search(rb"<!\s*(DOCTYPE|ENTITY)", raw, flags=re.IGNORECASE):
        raise URDFError(path, "DOCTYPE and ENTITY declarations are refused (entity expansion is unsafe "
                        "and URDF does not use it)")
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise URDFError(path, f"malformed XML ({exc})") from None
    if root.tag != "robot":
        raise URDFError(path, f"root element is <{root.tag}>, expected <robot>")
    reader = _Reader(path, Path(base_dir) if base_dir is not None else Path.cwd(), lenient_inertia)
    try:
        return reader.read(root)
    except RecursionError:
        raise URDFError(path, "elements are nested too deeply") from None


# ----------------------------------------------------------------------------------------------

class _Reader:
    def __init__(self, path: str, base_dir: Path, lenient_inertia: bool) -> None:
        self.path = path
        self.lenient_inertia = lenient_inertia
        self.base_dir = base_dir.resolve()
        self.meshes: list[MeshSpec] = []

    def fail(self, element: str | None, message: str, value=None):
        raise URDFError(self.path, message, element=element, value=value)

    # numbers ---------------------------------------------------------------------------------
    def number(self, el: ET.Element, attr: str, where: str, default: float | None = None) -> float:
        text = el.get(attr)
        if text is None:
            if default is None:
                self.fail(where, f"<{el.tag}> lacks the attribute '{attr}'")
            return default
        try:
            value = float(text)
        except ValueError:
            self.fail(where, f"<{el.tag} {attr}=\"{text}\"> is not a number", text)
        if not math.isfinite(value):
            self.fail(where, f"<{el.tag} {attr}=\"{text}\"> is not finite", text)
        return value

    def vector(self, el: ET.Element | None, attr: str, where: str, default: str, n: int = 3) -> np.ndarray:
        text = default if el is None else el.get(attr, default)
        parts = text.split()
        tag = "?" if el is None else el.tag
        if len(parts) != n:
            self.fail(where, f"<{tag} {attr}=\"{text}\"> needs {n} numbers, got {len(parts)}", text)
        try:
            values = np.array([float(s) for s in parts])
        except ValueError:
            self.fail(where, f"<{tag} {attr}=\"{text}\"> is not a list of numbers", text)
        if not np.all(np.isfinite(values)):
            self.fail(where, f"<{tag} {attr}=\"{text}\"> has a non-finite entry", text)
        return values

    def origin(self, parent: ET.Element, where: str) -> tuple[np.ndarray, np.ndarray]:
        el = parent.find("origin")
        return self.vector(el, "xyz", where, "0 0 0"), self.vector(el, "rpy", where, "0 0 0")

    # elements --------------------------------------------------------------------------------
    def read(self, root: ET.Element) -> URDFDescription:
        name = root.get("name")
        if not name:
            self.fail("<robot>", "lacks the attribute 'name'")
        link_elements = root.findall("link")
        if not link_elements:
            self.fail("<robot>", "has no <link>")
        if len(link_elements) > MAX_LINKS:
            self.fail("<robot>", f"has {len(link_elements)} links; more than {MAX_LINKS} are refused")
        links: dict[str, LinkSpec] = {}
        for el in link_elements:
            link = self.link(el)
            if link.name in links:
                self.fail(f"link '{link.name}'", "is defined twice (link names must be unique)", link.name)
            links[link.name] = link
        joints: dict[str, JointSpec] = {}
        for el in root.findall("joint"):
            joint = self.joint(el, links)
            if joint.name in joints:
                self.fail(f"joint '{joint.name}'", "is defined twice (joint names must be unique)", joint.name)
            joints[joint.name] = joint
        root_link = self.tree(links, joints)
        self.moved_mass(links, joints)
        return URDFDescription(self.path, ET.tostring(root, encoding="unicode"), name, links, joints,
                               root_link, tuple(self.meshes))

    def link(self, el: ET.Element) -> LinkSpec:
        name = el.get("name")
        if not name:
            self.fail("<link>", "lacks the attribute 'name'")
        where = f"link '{name}'"
        for kind in ("visual", "collision"):
            for geo_parent in el.findall(kind):
                self.origin(geo_parent, f"{where} {kind}")
                self.geometry(geo_parent, name, kind)
        inertial = el.find("inertial")
        zero3 = np.zeros(3)
        if inertial is None:
            return LinkSpec(name, 0.0, zero3, np.zeros((3, 3)), np.eye(3))
        where_i = f"{where} inertial"
        xyz, rpy = self.origin(inertial, where_i)
        mass_el = inertial.find("mass")
        if mass_el is None:
            self.fail(where_i, "lacks <mass>")
        mass = self.number(mass_el, "value", where_i)
        inertia_el = inertial.find("inertia")
        if inertia_el is None:
            self.fail(where_i, "lacks <inertia>")
        ixx, ixy, ixz, iyy, iyz, izz = (self.number(inertia_el, a, where_i)
                                        for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        if mass < 0:
            self.fail(where_i, f"mass {mass} kg is negative; expected a mass > 0", mass)
        if mass == 0:
            if np.any(inertia != 0):
                self.fail(where_i, "mass is 0 but the inertia is not: expected a mass > 0 "
                          "(or a massless link with all-zero inertia, or no <inertial>)", mass)
            return LinkSpec(name, 0.0, zero3, np.zeros((3, 3)), np.eye(3))
        self.check_inertia(where_i, inertia)
        return LinkSpec(name, mass, xyz, inertia, _rpy_matrix(rpy))

    def check_inertia(self, where: str, inertia: np.ndarray) -> None:
        moments = np.linalg.eigvalsh(inertia)
        scale = float(np.max(np.abs(moments)))
        written = "ixx={:.6g} iyy={:.6g} izz={:.6g} ixy={:.6g} ixz={:.6g} iyz={:.6g}".format(
            inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2])
        if moments[0] <= _REL_TOL * scale or scale == 0:
            self.fail(where, f"inertia ({written}) is not positive definite: principal moments "
                      f"{np.array2string(moments, precision=4)} kg m^2, expected all > 0", written)
        a, b, c = moments
        if c > a + b + _REL_TOL * scale:
            message = (f"inertia ({written}) breaks the triangle inequality: principal moments "
                       f"{a:.4g}, {b:.4g}, {c:.4g} kg m^2, expected the largest <= the sum of the others "
                       "(no rigid body has these)")
            if not self.lenient_inertia:
                self.fail(where, message + "; load with lenient_inertia=True (--lenient-inertia) to accept "
                          "it with a warning", written)
            warnings.warn(URDFWarning(f"{self.path}: {where}: {message}"), stacklevel=5)

    def geometry(self, parent: ET.Element, link: str, kind: str) -> None:
        where = f"link '{link}' {kind}"
        geo = parent.find("geometry")
        if geo is None or len(geo) != 1:
            self.fail(where, "needs a <geometry> with exactly one shape")
        shape = geo[0]
        if shape.tag == "box":
            size = self.vector(shape, "size", where, "")
            if np.any(size <= 0):
                self.fail(where, f"box size {size.tolist()} m, expected three sizes > 0", size.tolist())
        elif shape.tag == "cylinder":
            for a in ("radius", "length"):
                if self.number(shape, a, where) <= 0:
                    self.fail(where, f"cylinder {a} must be > 0", shape.get(a))
        elif shape.tag == "sphere":
            if self.number(shape, "radius", where) <= 0:
                self.fail(where, "sphere radius must be > 0", shape.get("radius"))
        elif shape.tag == "mesh":
            filename = shape.get("filename")
            if not filename:
                self.fail(where, "<mesh> lacks the attribute 'filename'")
            if shape.get("scale") is not None:
                self.vector(shape, "scale", where, "1 1 1")
            resolved = self.mesh_path(filename, where)
            shape.set("filename", str(resolved))
            self.meshes.append(MeshSpec(link, filename, resolved, kind))
        else:
            self.fail(where, f"unknown geometry <{shape.tag}>, expected box, cylinder, sphere or mesh")

    def mesh_path(self, filename: str, where: str) -> Path:
        if filename.startswith("package://"):
            rest = filename[len("package://"):]
            package, _, inner = rest.partition("/")
            root = _find_package(self.base_dir, package)
            if root is None:
                self.fail(where, f"mesh '{filename}': package '{package}' is not a folder above the URDF's "
                          f"folder {self.base_dir}", filename)
            return self.contained(root / inner, root, filename, where, "its package folder")
        if "://" in filename and not filename.startswith("file://"):
            self.fail(where, f"mesh '{filename}': only relative paths, file:// and package:// are accepted "
                      "(prosthand never fetches from a network)", filename)
        local = filename[len("file://"):] if filename.startswith("file://") else filename
        return self.contained(self.base_dir / local, self.base_dir, filename, where, "the URDF's folder")

    def contained(self, candidate: Path, root: Path, filename: str, where: str, what: str) -> Path:
        resolved = Path(os.path.realpath(candidate))
        root = Path(os.path.realpath(root))
        if resolved != root and root not in resolved.parents:
            self.fail(where, f"mesh '{filename}' resolves to {resolved}, which leaves {what} ({root})", filename)
        return resolved

    def joint(self, el: ET.Element, links: dict[str, LinkSpec]) -> JointSpec:
        name = el.get("name")
        if not name:
            self.fail("<joint>", "lacks the attribute 'name'")
        where = f"joint '{name}'"
        jtype = el.get("type")
        if jtype == "continuous":
            self.fail(where, "type 'continuous' is refused: Pinocchio represents it by (cos q, sin q), so the "
                      "configuration would no longer be a vector of angles; write type=\"revolute\" with "
                      "<limit lower=... upper=...> (e.g. -3.14159 and 3.14159) instead", jtype)
        if jtype in ("floating", "planar"):
            self.fail(where, f"type '{jtype}' is refused: prosthand models fixed-base hands", jtype)
        if jtype not in ("revolute", "prismatic", "fixed"):
            self.fail(where, f"type '{jtype}' is unknown, expected revolute, prismatic or fixed", jtype)
        if el.find("mimic") is not None:
            self.fail(where, "mimic joints are not supported (each joint must be actuated on its own)")
        ends = []
        for tag in ("parent", "child"):
            sub = el.find(tag)
            link = None if sub is None else sub.get("link")
            if not link:
                self.fail(where, f"lacks <{tag} link=...>")
            if link not in links:
                self.fail(where, f"{tag} link '{link}' does not exist", link)
            ends.append(link)
        if ends[0] == ends[1]:
            self.fail(where, f"parent and child are the same link '{ends[0]}'", ends[0])
        xyz, rpy = self.origin(el, where)
        if jtype == "fixed":
            return JointSpec(name, jtype, ends[0], ends[1], xyz, rpy, np.zeros(3))
        axis = self.vector(el.find("axis"), "xyz", where, "1 0 0")
        norm = float(np.linalg.norm(axis))
        if norm < 1e-9:
            self.fail(where, f"axis {axis.tolist()} is zero", axis.tolist())
        limit = el.find("limit")
        if limit is None:
            self.fail(where, f"a {jtype} joint needs <limit lower=... upper=... effort=... velocity=...>")
        lower, upper, effort, velocity = (self.number(limit, a, where) for a in ("lower", "upper", "effort", "velocity"))
        if lower > upper:
            self.fail(where, f"limit lower={lower} > upper={upper}", (lower, upper))
        if effort < 0 or velocity < 0:
            self.fail(where, f"limit effort={effort} and velocity={velocity} must be >= 0", (effort, velocity))
        return JointSpec(name, jtype, ends[0], ends[1], xyz, rpy, axis / norm, lower, upper, effort, velocity)

    def tree(self, links: dict[str, LinkSpec], joints: dict[str, JointSpec]) -> str:
        parent_joint: dict[str, str] = {}
        for j in joints.values():
            if j.child in parent_joint:
                self.fail(f"link '{j.child}'", f"is the child of two joints ('{parent_joint[j.child]}' and "
                          f"'{j.name}'); a URDF is a tree", j.child)
            parent_joint[j.child] = j.name
        roots = [name for name in links if name not in parent_joint]
        if not roots:
            self.fail("<robot>", "has no root link: every link is some joint's child, so the joints form a cycle")
        if len(roots) > 1:
            self.fail("<robot>", f"has {len(roots)} root links ({', '.join(roots[:5])}"
                      f"{', ...' if len(roots) > 5 else ''}); expected one, connected to the others by joints",
                      roots)
        children: dict[str, list[str]] = {}
        for j in joints.values():
            children.setdefault(j.parent, []).append(j.child)
        reached, stack = {roots[0]}, [roots[0]]
        while stack:
            for child in children.get(stack.pop(), []):
                if child not in reached:
                    reached.add(child)
                    stack.append(child)
        lost = [name for name in links if name not in reached]
        if lost:
            self.fail(f"link '{lost[0]}'", f"is not reachable from the root link '{roots[0]}' "
                      f"({len(lost)} link(s) lost; their joints form a cycle)", lost)
        return roots[0]

    def moved_mass(self, links: dict[str, LinkSpec], joints: dict[str, JointSpec]) -> None:
        by_parent: dict[str, list[str]] = {}
        for j in joints.values():
            by_parent.setdefault(j.parent, []).append(j.child)
        for j in joints.values():
            if j.type not in MOVABLE:
                continue
            total, stack = 0.0, [j.child]
            while stack:
                link = stack.pop()
                total += links[link].mass
                stack.extend(by_parent.get(link, []))
            if total <= 0:
                self.fail(f"joint '{j.name}'", "moves no mass (its child subtree is massless), so the mass "
                          "matrix would be singular; give the child link an <inertial> with a mass > 0")


def _find_package(start: Path, package: str) -> Path | None:
    """The nearest folder named `package` at or above `start` (ROS's package:// lookup, offline)."""
    for folder in (start, *start.parents):
        if folder.name == package:
            return folder
        if (folder / package).is_dir():
            return folder / package
    return None


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])
