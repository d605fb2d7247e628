"""Read and validate a URDF before anything reaches Pinocchio.

Pinocchio's URDF parser (urdfdom) accepts non-physical models silently (a negative
mass, an indefinite inertia, a mass of ``nan``, a kinematic cycle whose subtree it
drops), and it drops an ``<inertial>`` whose numbers it cannot parse (``1_0``, `` 0.5 ``)
with a message on the C stderr, keeping the link massless. prosthand therefore
reads the file itself, with the standard library's XML parser, refuses anything
that is not a fixed-base tree of revolute, prismatic and fixed joints with
physical inertias, and hands Pinocchio a *canonical* URDF written from the values
it validated (:attr:`URDFDescription.xml`): every number rewritten as the double
that was checked, defaults written out, mesh filenames made absolute, and only the
elements listed below kept. Pinocchio can therefore never read a value that was
not checked. Every refusal is a :class:`~prosthand.errors.URDFError` naming the
file, the element and the value.

What is refused, and why:

* unreadable files, anything but a regular file (a FIFO, a device or a folder is refused
  without being opened for a blocking read), files over :data:`MAX_BYTES` (and no more than
  that is ever read: a file growing meanwhile is refused), empty files, bytes that are not
  UTF-8 (URDF files are UTF-8), malformed XML, a root element other than
  ``<robot>``, a ``version`` other than 1.0 to 1.2;
* any ``<!DOCTYPE``/``<!ENTITY`` (entity expansion is a denial-of-service vector
  and URDF never needs it);
* missing or duplicate link and joint names, joints naming links that do not
  exist, a link that is the child of two joints, several root links, no root
  link (a cycle), links not reachable from the root, more than
  :data:`MAX_LINKS` links or joints, no revolute or prismatic joint or more than
  :data:`MAX_MOVABLE_JOINTS` of them (Pinocchio's memory grows as their cube),
  more than :data:`MAX_GEOMETRIES` ``<visual>`` or ``<collision>`` elements
  (Pinocchio's geometry build takes time quadratic or worse in their number);
* an element given twice where URDF reads one (a second ``<inertial>`` in a link;
  ``<origin>``, ``<limit>``, ``<axis>``... in a joint; ``<origin>``, ``<mass>``,
  ``<inertia>`` in an inertial; ``<origin>``, ``<geometry>``, ``<material>`` in a
  visual), which other readers would silently ignore; an element whose name differs
  from a URDF element's only in case (``<Inertial>``: the link would silently be
  massless);
* ``continuous``, ``floating`` and ``planar`` joints (Pinocchio gives a
  continuous joint two configuration coordinates, ``cos`` and ``sin``, so q would
  no longer be a vector of angles; write ``revolute`` with explicit limits
  instead), mimic joints, revolute/prismatic joints without a complete
  ``<limit lower upper effort velocity>``, or with lower > upper, a zero axis;
* numbers that are not plain decimals (``1.5``, ``-2e-3``; not ``1_0``, ``0x1``),
  non-finite numbers, numbers beyond +-:data:`MAX_MAGNITUDE`, vectors of the wrong length;
* a mass < 0, a mass of 0 with a non-zero inertia, an inertia that is not
  symmetric positive definite or whose principal moments break the triangle
  inequality (with ``lenient_inertia=True`` the triangle inequality only warns,
  :class:`~prosthand.errors.URDFWarning`: such bodies are not rigid bodies, but
  their mass matrix stays positive definite, and some published URDFs, the
  Allegro hand's fingertips among them, have them), a movable joint that moves no
  mass (the mass matrix would be singular). An ``<inertial>`` whose mass and
  inertia are all zero is read as no inertial (a massless frame link), as ROS
  tools do;
* mesh and texture filenames that leave the URDF's folder (relative, absolute or
  ``file://`` paths) or their package (``package://``), and any network URL. A
  ``package://NAME/...`` resolves, offline, to the nearest folder named NAME at
  or above the URDF's folder, or to the subfolder NAME of the URDF's folder;
* colours that are not four numbers in [0, 1], top-level materials defined twice
  or with neither colour nor texture.

Any other unknown element inside ``<robot>``, ``<link>``, ``<joint>``, ``<inertial>``,
``<visual>``, ``<collision>`` or ``<material>`` is ignored with one
:class:`~prosthand.errors.URDFWarning` per file that lists them, except the known
extensions, ignored silently: ``<gazebo>``, ``<transmission>``, ``<ros2_control>`` and
``<sensor>`` in the robot, ``<contact>`` (PyBullet) in a link, ``<material>`` and
``<verbose>`` in a collision, and elements of an XML namespace (e.g. ``drake:``) other
than xacro's (an unexpanded xacro file).

What is kept for Pinocchio: the robot's name; top-level materials; links with
their inertial, visuals (origin, geometry, material) and collisions; joints with
parent, child, origin, axis, limit and ``<dynamics damping friction>``. Other
elements (``<transmission>``, ``<gazebo>``, ``<calibration>``,
``<safety_controller>``, a fixed joint's ``<limit>``) are not used by prosthand
and are left out. A visual naming a material that is defined nowhere (e.g. a
Gazebo material) loses it, with a :class:`~prosthand.errors.URDFWarning`; one
defined with a colour inside another visual is found (urdfdom makes it global).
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

from .._reading import read_regular
from ..errors import URDFError, URDFWarning

__all__ = ["URDFDescription", "LinkSpec", "JointSpec", "MeshSpec", "read_urdf", "parse_urdf",
           "MAX_BYTES", "MAX_LINKS", "MAX_MOVABLE_JOINTS", "MAX_MAGNITUDE", "MAX_GEOMETRIES"]

MAX_BYTES = 4_000_000  # larger URDFs are refused unparsed (common robots take < 0.3 MB; 4 MB parse in < 0.5 s)
MAX_LINKS = 1000  # more links (or joints) are refused (Pinocchio's parser recurses once per link)
# More revolute/prismatic joints are refused: a pin.Data holds O(nv^3) numbers (400 joints in
# a chain take 4 GB and seconds to allocate); a hand has 14 to 30, a humanoid about 60.
MAX_MOVABLE_JOINTS = 100
# More <visual> (or <collision>) elements are refused: Pinocchio's geometry build checks each new
# name against all before it, in time quadratic or worse (boxes in one link: 1000 take 0.5 s, 2000
# take 4 s, 4000 take 37 s); a robot has tens, a detailed humanoid a few hundred.
MAX_GEOMETRIES = 1000
MOVABLE = ("revolute", "prismatic")
_REL_TOL = 1e-12  # relative tolerance of the inertia checks
# A plain decimal number, as the URDF specification and C++'s strtod agree on it.
_NUMBER = re.compile(r"\s*[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\s*")
_NON_FINITE = re.compile(r"\s*[+-]?(?:nan|inf|infinity)\s*", re.IGNORECASE)
_PACKAGE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]{0,254}")
_VERSION = re.compile(r"1\.[0-2]")
_SHOW = 60  # characters of a value shown in a message
_UNKNOWN_LISTED = 5  # unknown elements named in the warning before "..."
# The children of each URDF element: (URDF's own, those of them read only once, extensions that other
# tools read and prosthand ignores silently). Other children are ignored with a URDFWarning.
_JOINT_CHILDREN = frozenset({"parent", "child", "origin", "axis", "limit", "dynamics", "calibration", "mimic",
                             "safety_controller"})
_CHILDREN: dict[str, tuple[frozenset[str], frozenset[str], frozenset[str]]] = {
    "robot": (frozenset({"link", "joint", "material"}), frozenset(),
              frozenset({"gazebo", "transmission", "ros2_control", "sensor"})),
    "link": (frozenset({"inertial", "visual", "collision"}), frozenset({"inertial"}), frozenset({"contact"})),
    "joint": (_JOINT_CHILDREN, _JOINT_CHILDREN, frozenset()),
    "inertial": (frozenset({"origin", "mass", "inertia"}),) * 2 + (frozenset(),),
    "visual": (frozenset({"origin", "geometry", "material"}),) * 2 + (frozenset(),),
    "collision": (frozenset({"origin", "geometry"}),) * 2 + (frozenset({"material", "verbose"}),),
    "material": (frozenset({"color", "texture"}),) * 2 + (frozenset(),),
}
# Larger magnitudes are refused: no robot has them, and their squares and products (m l^2,
# |x|^2 in a norm) would overflow to inf in the dynamics.
MAX_MAGNITUDE = 1e20


@dataclass(frozen=True)
class MeshSpec:
    """A mesh named by a visual or collision element.

    Attributes:
        link: The owning link's name.
        filename: The filename as written in the URDF.
        path: The resolved absolute path (it may not exist: :func:`~prosthand.model.load_hand` checks the
            file, see :mod:`prosthand.model.meshes`).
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
        inertia: (3, 3) inertia about the centre of mass in the inertial frame's axes, kg m^2.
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
    """A validated URDF: its canonical text, links and joints, and the root link.

    Attributes:
        path: The file, or ``"<string>"``.
        xml: The canonical URDF handed to Pinocchio: only validated elements, every
            number written as the double that was checked, mesh filenames absolute.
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

    Only a regular file of at most :data:`MAX_BYTES` is read, and no more than that (a FIFO, a
    device or a folder is refused without blocking, a file that grows meanwhile is refused: see
    :mod:`prosthand._reading`).

    Raises:
        URDFError: The file cannot be read or is not a valid fixed-base URDF.
    """
    try:
        name = str(Path(path))
    except TypeError:
        name = _show(path)  # read_regular refuses it: "expected a file path, got int"
    shown = name if name.isprintable() else _show(name)  # one line whatever the path holds

    def bad(message: str) -> URDFError:
        return URDFError(shown, message, value=path)

    data = read_regular(path, MAX_BYTES, bad, what="URDFs")
    try:
        base_dir = Path(path).resolve().parent
    except (OSError, RuntimeError) as exc:  # a symlink loop met by resolve()
        raise bad(f"cannot be read ({getattr(exc, 'strerror', None) or exc})") from None
    return parse_urdf(data, path=name, base_dir=base_dir, lenient_inertia=lenient_inertia)


def parse_urdf(data: bytes | str, *, path: str = "<string>", base_dir: Path | None = None,
               lenient_inertia: bool = False) -> URDFDescription:
    """Validate URDF text. Relative mesh paths resolve against `base_dir` (default: cwd).

    Raises:
        URDFError: As listed in the module docstring.
    """
    raw = data.encode("utf-8", errors="surrogatepass") if isinstance(data, str) else bytes(data)
    if len(raw) > MAX_BYTES:
        raise URDFError(path, f"text is {len(raw)} bytes; URDFs over {MAX_BYTES} bytes are refused")
    text = _decode(raw, path)
    if not text.strip():
        raise URDFError(path, "the file is empty; expected a <robot> element")
    # Decoded first, so that no other encoding (UTF-16, say) can hide a declaration from this test.
    declaration = re.search(r"<!\s*(DOCTYPE|ENTITY)[^>\[]{0,40}", text, flags=re.IGNORECASE)
    if declaration:
        line = text.count("\n", 0, declaration.start()) + 1
        raise URDFError(path, f"'{_show(declaration.group().strip())}' at line {line}: DOCTYPE and ENTITY "
                        "declarations are refused (entity expansion is unsafe and URDF does not use it)",
                        value=declaration.group())
    try:
        root = ET.fromstring(text)  # a str is parsed as UTF-8 whatever the XML declaration says
    except ET.ParseError as exc:
        raise URDFError(path, f"malformed XML ({exc})") from None
    if root.tag != "robot":
        raise URDFError(path, f"root element is <{_show(root.tag)}>, expected <robot>", value=root.tag)
    reader = _Reader(path, Path(base_dir) if base_dir is not None else Path.cwd(), lenient_inertia)
    return reader.read(root)


def _decode(raw: bytes, path: str) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        byte = raw[exc.start:exc.start + 1].hex()
        raise URDFError(path, f"byte 0x{byte} at offset {exc.start} (line {line}) is not UTF-8; URDF files "
                        "are UTF-8 text", value=f"0x{byte}") from None


def _show(text: object) -> str:
    """`text` for a one-line message: control characters escaped, long values cut."""
    s = "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))
    return s if len(s) <= _SHOW else s[:_SHOW] + "..."


def _num(x: float) -> str:
    """The shortest text that C++'s strtod reads back as the same double."""
    return repr(float(x))


def _nums(xs) -> str:
    return " ".join(_num(x) for x in xs)


# ----------------------------------------------------------------------------------------------

class _Reader:
    """Validates one URDF tree and writes its canonical copy (``self.out``)."""

    def __init__(self, path: str, base_dir: Path, lenient_inertia: bool) -> None:
        self.path = path
        self.lenient_inertia = lenient_inertia
        self.base_dir = base_dir.resolve()
        self.meshes: list[MeshSpec] = []
        self.materials: set[str] = set()
        self.undefined_materials: dict[str, list[str]] = {}  # name -> the visuals that use it
        self.inline_materials: dict[str, ET.Element] = {}  # name -> its first definition inside a visual
        self.unknown: list[str] = []  # "<tag> in where" of every unknown element, in file order

    def fail(self, element: str | None, message: str, value=None):
        raise URDFError(self.path, message, element=element, value=value)

    def check_children(self, el: ET.Element, where: str) -> None:
        """Refuse a repeated single element or a miscased URDF element among `el`'s children; note unknown ones."""
        own, single, extensions = _CHILDREN[el.tag]
        counts: dict[str, int] = {}
        for child in el:
            tag = child.tag
            counts[tag] = counts.get(tag, 0) + 1
            if tag in own or tag in extensions:
                continue
            if tag.startswith("{") and "xacro" not in tag:  # a namespaced extension (drake:, ...)
                continue
            near = next((t for t in sorted(own) if t.lower() == tag.lower()), None)
            if near is not None:
                self.fail(where, f"<{_show(tag)}> is not a URDF element (element names are case-sensitive); did "
                          f"you mean <{near}>?", tag)
            self.unknown.append(f"<{_show(tag)}> in {where}")
        for tag in sorted(single):
            if counts.get(tag, 0) > 1:
                self.fail(where, f"has {counts[tag]} <{tag}> elements; expected at most one (other URDF readers "
                          "silently use the first)", tag)

    # numbers ---------------------------------------------------------------------------------
    def parse_number(self, text: str, shown: str, where: str) -> float:
        if _NON_FINITE.fullmatch(text):
            self.fail(where, f"{shown} is not finite; expected a finite number", text)
        if not _NUMBER.fullmatch(text):
            self.fail(where, f"{shown} is not a number (expected a plain decimal such as 0.04 or -1.5e-3)", text)
        value = float(text)
        if not math.isfinite(value):
            self.fail(where, f"{shown} overflows to {value}; expected a finite number", text)
        if abs(value) > MAX_MAGNITUDE:
            self.fail(where, f"{shown} is beyond +-{MAX_MAGNITUDE:g}; such numbers would overflow the dynamics",
                      text)
        return value

    def number(self, el: ET.Element, attr: str, where: str, default: float | None = None) -> float:
        text = el.get(attr)
        if text is None:
            if default is None:
                self.fail(where, f"<{el.tag}> lacks the attribute '{attr}'", attr)
            return default
        return self.parse_number(text, f"<{el.tag} {attr}=\"{_show(text)}\">", where)

    def vector(self, el: ET.Element | None, attr: str, where: str, default: str | None, n: int = 3) -> np.ndarray:
        text = default if el is None else el.get(attr, default)
        tag = "?" if el is None else el.tag
        if text is None:
            self.fail(where, f"<{tag}> lacks the attribute '{attr}' ({n} numbers)", attr)
        shown = f"<{tag} {attr}=\"{_show(text)}\">"
        parts = text.split()
        if len(parts) != n:
            self.fail(where, f"{shown} needs {n} numbers, got {len(parts)}", text)
        return np.array([self.parse_number(s, f"{shown} entry '{_show(s)}'", where) for s in parts])

    def origin(self, src: ET.Element, where: str, out: ET.Element) -> tuple[np.ndarray, np.ndarray]:
        """Read `src`'s ``<origin>`` and write it, canonical, into `out`."""
        el = src.find("origin")
        xyz, rpy = self.vector(el, "xyz", where, "0 0 0"), self.vector(el, "rpy", where, "0 0 0")
        ET.SubElement(out, "origin", xyz=_nums(xyz), rpy=_nums(rpy))
        return xyz, rpy

    def name(self, el: ET.Element, where: str) -> str:
        name = el.get("name")
        if not name or not name.strip():
            self.fail(where, "lacks the attribute 'name'", name)
        return name

    # robot -----------------------------------------------------------------------------------
    def read(self, root: ET.Element) -> URDFDescription:
        name = self.name(root, "<robot>")
        version = root.get("version")
        if version is not None and not _VERSION.fullmatch(version.strip()):
            self.fail("<robot>", f"version=\"{_show(version)}\" is not a URDF version prosthand reads "
                      "(1.0 to 1.2)", version)
        out = ET.Element("robot", name=name)
        self.check_children(root, "<robot>")
        for el in root.findall("material"):
            self.top_material(el, out)
        # A material given a colour inside one visual may be named by others (urdfdom makes it global).
        for el in root.findall("link/visual/material"):
            if el.get("name") and (el.find("color") is not None or el.find("texture") is not None):
                self.inline_materials.setdefault(el.get("name"), el)
        link_elements, joint_elements = root.findall("link"), root.findall("joint")
        if not link_elements:
            self.fail("<robot>", "has no <link>")
        for what, found in (("links", link_elements), ("joints", joint_elements)):
            if len(found) > MAX_LINKS:
                self.fail("<robot>", f"has {len(found)} {what}; more than {MAX_LINKS} are refused", len(found))
        for kind in ("visual", "collision"):
            count = len(root.findall(f"link/{kind}"))
            if count > MAX_GEOMETRIES:
                self.fail("<robot>", f"has {count} <{kind}> elements; more than {MAX_GEOMETRIES} are refused "
                          "(Pinocchio's geometry build takes time quadratic or worse in their number)", count)
        links: dict[str, LinkSpec] = {}
        for el in link_elements:
            link = self.link(el, out)
            if link.name in links:
                self.fail(f"link '{_show(link.name)}'", "is defined twice (link names must be unique)", link.name)
            links[link.name] = link
        joints: dict[str, JointSpec] = {}
        for el in joint_elements:
            joint = self.joint(el, links, out)
            if joint.name in joints:
                self.fail(f"joint '{_show(joint.name)}'", "is defined twice (joint names must be unique)",
                          joint.name)
            joints[joint.name] = joint
        root_link = self.tree(links, joints)
        movable = sum(j.type in MOVABLE for j in joints.values())
        if not movable:
            self.fail("<robot>", "has no revolute or prismatic joint; expected at least one")
        if movable > MAX_MOVABLE_JOINTS:
            self.fail("<robot>", f"has {movable} revolute or prismatic joints; more than {MAX_MOVABLE_JOINTS} "
                      "are refused (Pinocchio's memory grows as their cube)", movable)
        self.moved_mass(links, joints)
        if self.undefined_materials:
            names = ", ".join(f"'{_show(n)}'" for n in self.undefined_materials)
            count = sum(map(len, self.undefined_materials.values()))
            message = f"material(s) {names} are defined nowhere in the file; {count} visual(s) have no colour"
            warnings.warn(URDFWarning(f"{self.path}: {message}"), stacklevel=5)  # load_hand's caller
        if self.unknown:
            listed = ", ".join(self.unknown[:_UNKNOWN_LISTED])
            more = f" and {len(self.unknown) - _UNKNOWN_LISTED} more" if len(self.unknown) > _UNKNOWN_LISTED else ""
            warnings.warn(URDFWarning(f"{self.path}: {len(self.unknown)} element(s) that are not part of URDF are "
                                      f"ignored: {listed}{more}"), stacklevel=5)
        return URDFDescription(self.path, ET.tostring(out, encoding="unicode"), name, links, joints,
                               root_link, tuple(self.meshes))

    # materials -------------------------------------------------------------------------------
    def colour_and_texture(self, el: ET.Element, where: str, out: ET.Element) -> bool:
        """Copy `el`'s valid ``<color>``/``<texture>`` into `out`; whether it has either."""
        colour, texture = el.find("color"), el.find("texture")
        if colour is not None:
            rgba = self.vector(colour, "rgba", where, None, 4)
            if np.any(rgba < 0) or np.any(rgba > 1):
                self.fail(where, f"<color rgba=\"{_show(colour.get('rgba'))}\"> expected four numbers in [0, 1]",
                          colour.get("rgba"))
            ET.SubElement(out, "color", rgba=_nums(rgba))
        if texture is not None:
            filename = texture.get("filename")
            if not filename:
                self.fail(where, "<texture> lacks the attribute 'filename'", filename)
            ET.SubElement(out, "texture", filename=str(self.file_path(filename, where, "texture")))
        return colour is not None or texture is not None

    def top_material(self, el: ET.Element, out: ET.Element) -> None:
        name = self.name(el, "<robot> <material>")
        where = f"material '{_show(name)}'"
        if name in self.materials:
            self.fail(where, "is defined twice (material names must be unique)", name)
        self.check_children(el, where)
        material = ET.Element("material", name=name)
        if not self.colour_and_texture(el, where, material):
            self.fail(where, "needs a <color rgba=...> or a <texture filename=...>", name)
        self.materials.add(name)
        out.append(material)

    def visual_material(self, el: ET.Element, where: str, out: ET.Element) -> None:
        name = el.get("name", "")  # may be empty when the colour is given inline
        self.check_children(el, f"{where} material '{_show(name)}'")
        material = ET.Element("material", name=name)
        if self.colour_and_texture(el, f"{where} material '{_show(name)}'", material) or name in self.materials:
            out.append(material)
        elif name in self.inline_materials:  # defined inside another visual: copy its colour here
            self.colour_and_texture(self.inline_materials[name], f"{where} material '{_show(name)}'", material)
            out.append(material)
        else:  # e.g. a Gazebo material; urdfdom would complain on the C stderr
            self.undefined_materials.setdefault(name, []).append(where)

    # links -----------------------------------------------------------------------------------
    def link(self, el: ET.Element, out: ET.Element) -> LinkSpec:
        name = self.name(el, "<link>")
        where = f"link '{_show(name)}'"
        self.check_children(el, where)
        out_link = ET.SubElement(out, "link", name=name)
        spec = self.inertial(el.find("inertial"), name, f"{where} inertial", out_link)
        for kind in ("visual", "collision"):
            for shape in el.findall(kind):
                self.geometry_element(shape, name, kind, f"{where} {kind}", out_link)
        return spec

    def inertial(self, inertial: ET.Element | None, name: str, where: str, out_link: ET.Element) -> LinkSpec:
        massless = LinkSpec(name, 0.0, np.zeros(3), np.zeros((3, 3)), np.eye(3))
        if inertial is None:
            return massless
        self.check_children(inertial, where)
        out = ET.Element("inertial")
        xyz, rpy = self.origin(inertial, where, out)
        mass_el = inertial.find("mass")
        if mass_el is None:
            self.fail(where, "lacks <mass value=...>")
        mass = self.number(mass_el, "value", where)
        inertia_el = inertial.find("inertia")
        if inertia_el is None:
            self.fail(where, "lacks <inertia ixx=... ixy=... ixz=... iyy=... iyz=... izz=...>")
        names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        ixx, ixy, ixz, iyy, iyz, izz = (self.number(inertia_el, a, where) for a in names)
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        if mass < 0:
            self.fail(where, f"<mass value=\"{_show(mass_el.get('value'))}\"> is negative; expected a mass > 0 kg",
                      mass)
        if mass == 0:
            if np.any(inertia != 0):
                self.fail(where, f"<mass value=\"{_show(mass_el.get('value'))}\"> is 0 but the inertia is not: "
                          "expected a mass > 0 (or a massless link with all-zero inertia, or no <inertial>)", mass)
            return massless  # a massless frame link; Pinocchio reads an absent inertial as zero
        self.check_inertia(where, inertia)
        ET.SubElement(out, "mass", value=_num(mass))
        ET.SubElement(out, "inertia", {a: _num(v) for a, v in zip(names, (ixx, ixy, ixz, iyy, iyz, izz))})
        out_link.append(out)
        return LinkSpec(name, mass, xyz, inertia, _rpy_matrix(rpy))

    def check_inertia(self, where: str, inertia: np.ndarray) -> None:
        moments = np.linalg.eigvalsh(inertia)
        scale = float(np.max(np.abs(moments)))
        written = "ixx={:.6g} iyy={:.6g} izz={:.6g} ixy={:.6g} ixz={:.6g} iyz={:.6g}".format(
            inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2])
        if not np.all(np.isfinite(moments)) or scale == 0 or moments[0] <= _REL_TOL * scale:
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
            warnings.warn(URDFWarning(f"{self.path}: {where}: {message}"), stacklevel=8)  # load_hand's caller

    # geometry --------------------------------------------------------------------------------
    def geometry_element(self, el: ET.Element, link: str, kind: str, where: str, out_link: ET.Element) -> None:
        self.check_children(el, where)
        out = ET.SubElement(out_link, kind)
        if el.get("name"):
            out.set("name", el.get("name"))
        self.origin(el, where, out)
        self.geometry(el, link, kind, where, out)
        material = el.find("material") if kind == "visual" else None
        if material is not None:
            self.visual_material(material, where, out)

    def geometry(self, parent: ET.Element, link: str, kind: str, where: str, out_parent: ET.Element) -> None:
        geo = parent.find("geometry")
        if geo is None or len(geo) != 1:
            self.fail(where, "needs a <geometry> with exactly one shape (box, cylinder, sphere or mesh)")
        shape = geo[0]
        out = ET.SubElement(ET.SubElement(out_parent, "geometry"), shape.tag)
        if shape.tag == "box":
            size = self.vector(shape, "size", where, None)
            if np.any(size <= 0):
                self.fail(where, f"<box size=\"{_show(shape.get('size'))}\"> expected three sizes > 0 m",
                          shape.get("size"))
            out.set("size", _nums(size))
        elif shape.tag in ("cylinder", "sphere"):
            for a in ("radius", "length") if shape.tag == "cylinder" else ("radius",):
                value = self.number(shape, a, where)
                if value <= 0:
                    self.fail(where, f"<{shape.tag} {a}=\"{_show(shape.get(a))}\"> expected a {a} > 0 m",
                              shape.get(a))
                out.set(a, _num(value))
        elif shape.tag == "mesh":
            filename = shape.get("filename")
            if not filename:
                self.fail(where, "<mesh> lacks the attribute 'filename'", filename)
            if shape.get("scale") is not None:
                out.set("scale", _nums(self.vector(shape, "scale", where, None)))
            resolved = self.file_path(filename, where, "mesh")
            out.set("filename", str(resolved))
            self.meshes.append(MeshSpec(link, filename, resolved, kind))
        else:
            self.fail(where, f"unknown geometry <{_show(shape.tag)}>, expected box, cylinder, sphere or mesh",
                      shape.tag)

    def file_path(self, filename: str, where: str, what: str) -> Path:
        """The absolute path of a mesh or texture `filename`, refused if it leaves its folder."""
        shown = f"{what} '{_show(filename)}'"
        if filename.startswith("package://"):
            package, _, inner = filename[len("package://"):].partition("/")
            if not _PACKAGE.fullmatch(package) or package in (".", ".."):
                self.fail(where, f"{shown}: '{_show(package)}' is not a package name", filename)
            root = _find_package(self.base_dir, package)
            if root is None:
                self.fail(where, f"{shown}: package '{package}' is neither a folder at or above the URDF's "
                          f"folder {self.base_dir} nor a subfolder of it", filename)
            return self.contained(root / inner, root, filename, where, shown, "its package folder")
        if "://" in filename and not filename.startswith("file://"):
            self.fail(where, f"{shown}: only relative paths, file:// and package:// are accepted "
                      "(prosthand never fetches from a network)", filename)
        local = filename[len("file://"):] if filename.startswith("file://") else filename
        return self.contained(self.base_dir / local, self.base_dir, filename, where, shown, "the URDF's folder")

    def contained(self, candidate: Path, root: Path, filename: str, where: str, shown: str, what: str) -> Path:
        resolved = Path(os.path.realpath(candidate))
        root = Path(os.path.realpath(root))
        if resolved != root and root not in resolved.parents:
            self.fail(where, f"{shown} resolves to {_show(resolved)}, which leaves {what} ({root})", filename)
        return resolved

    # joints ----------------------------------------------------------------------------------
    def joint(self, el: ET.Element, links: dict[str, LinkSpec], out: ET.Element) -> JointSpec:
        name = self.name(el, "<joint>")
        where = f"joint '{_show(name)}'"
        self.check_children(el, where)
        jtype = el.get("type")
        if jtype == "continuous":
            self.fail(where, "type 'continuous' is refused: Pinocchio represents it by (cos q, sin q), so the "
                      "configuration would no longer be a vector of angles (nq = 2 coordinates for nv = 1 speed, "
                      "which breaks q-space arithmetic: plans, tracking errors q - qd, limits and the regressor "
                      "laws); write type=\"revolute\" with <limit lower=... upper=... effort=... velocity=...> "
                      "(the real range, or -3.14159 and 3.14159) instead", jtype)
        if jtype in ("floating", "planar"):
            self.fail(where, f"type '{jtype}' is refused: prosthand models fixed-base hands, whose joints are "
                      "revolute, prismatic or fixed", jtype)
        if jtype not in ("revolute", "prismatic", "fixed"):
            self.fail(where, f"type '{_show(jtype)}' is unknown, expected revolute, prismatic or fixed", jtype)
        if el.find("mimic") is not None:
            self.fail(where, "mimic joints are not supported (each joint must be actuated on its own)", "mimic")
        out_joint = ET.SubElement(out, "joint", name=name, type=jtype)
        ends = []
        for tag in ("parent", "child"):
            sub = el.find(tag)
            link = None if sub is None else sub.get("link")
            if not link:
                self.fail(where, f"lacks <{tag} link=...>", link)
            if link not in links:
                self.fail(where, f"<{tag} link=\"{_show(link)}\">: link '{_show(link)}' does not exist", link)
            ET.SubElement(out_joint, tag, link=link)
            ends.append(link)
        if ends[0] == ends[1]:
            self.fail(where, f"parent and child are the same link '{_show(ends[0])}'", ends[0])
        xyz, rpy = self.origin(el, where, out_joint)
        if jtype == "fixed":
            return JointSpec(name, jtype, ends[0], ends[1], xyz, rpy, np.zeros(3))
        axis_el = el.find("axis")
        axis = self.vector(axis_el, "xyz", where, "1 0 0")
        norm = float(np.linalg.norm(axis))
        if norm < 1e-9:
            self.fail(where, f"<axis xyz=\"{_show(axis_el.get('xyz'))}\"> is zero; expected a direction",
                      axis.tolist())
        ET.SubElement(out_joint, "axis", xyz=_nums(axis / norm))
        lower, upper, effort, velocity = self.limit(el, jtype, where, out_joint)
        self.dynamics(el, where, out_joint)
        return JointSpec(name, jtype, ends[0], ends[1], xyz, rpy, axis / norm, lower, upper, effort, velocity)

    def limit(self, el: ET.Element, jtype: str, where: str, out_joint: ET.Element) -> tuple[float, ...]:
        limit = el.find("limit")
        if limit is None:
            self.fail(where, f"a {jtype} joint needs <limit lower=... upper=... effort=... velocity=...>", "limit")
        names = ("lower", "upper", "effort", "velocity")
        lower, upper, effort, velocity = (self.number(limit, a, where) for a in names)
        if lower > upper:
            self.fail(where, f"<limit lower=\"{_show(limit.get('lower'))}\" upper=\"{_show(limit.get('upper'))}\">"
                      f": lower > upper; expected lower <= upper", (lower, upper))
        for a, value in (("effort", effort), ("velocity", velocity)):
            if value < 0:
                self.fail(where, f"<limit {a}=\"{_show(limit.get(a))}\"> is negative; expected >= 0", value)
        ET.SubElement(out_joint, "limit", {a: _num(v) for a, v in zip(names, (lower, upper, effort, velocity))})
        return lower, upper, effort, velocity

    def dynamics(self, el: ET.Element, where: str, out_joint: ET.Element) -> None:
        dyn = el.find("dynamics")
        if dyn is None:
            return
        values = {a: self.number(dyn, a, where, 0.0) for a in ("damping", "friction")}
        for a, value in values.items():
            if value < 0:
                self.fail(where, f"<dynamics {a}=\"{_show(dyn.get(a))}\"> is negative; expected >= 0", value)
        ET.SubElement(out_joint, "dynamics", {a: _num(v) for a, v in values.items()})

    # structure -------------------------------------------------------------------------------
    def tree(self, links: dict[str, LinkSpec], joints: dict[str, JointSpec]) -> str:
        parent_joint: dict[str, str] = {}
        for j in joints.values():
            if j.child in parent_joint:
                self.fail(f"link '{_show(j.child)}'", f"is the child of two joints ('{_show(parent_joint[j.child])}'"
                          f" and '{_show(j.name)}'); a URDF is a tree", j.child)
            parent_joint[j.child] = j.name
        roots = [name for name in links if name not in parent_joint]
        if not roots:
            cycle = [next(iter(links))]
            while cycle.count(cycle[-1]) < 2:  # walk up from any link until a link repeats
                cycle.append(joints[parent_joint[cycle[-1]]].parent)
            cycle = cycle[cycle.index(cycle[-1]):][::-1]
            shown = " -> ".join(f"'{_show(c)}'" for c in cycle[:8]) + (" -> ..." if len(cycle) > 8 else "")
            self.fail("<robot>", f"has no root link: every link is some joint's child, so the joints form a "
                      f"cycle ({shown})", cycle)
        if len(roots) > 1:
            shown = ", ".join(f"'{_show(r)}'" for r in roots[:5])
            self.fail("<robot>", f"has {len(roots)} root links ({shown}{', ...' if len(roots) > 5 else ''}); "
                      "expected one, connected to the others by joints", roots)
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
            self.fail(f"link '{_show(lost[0])}'", f"is not reachable from the root link '{_show(roots[0])}' "
                      f"({len(lost)} link(s) lost; their joints form a cycle)", lost)
        return roots[0]

    def moved_mass(self, links: dict[str, LinkSpec], joints: dict[str, JointSpec]) -> None:
        by_parent: dict[str, list[str]] = {}
        for j in joints.values():
            by_parent.setdefault(j.parent, []).append(j.child)
        subtree_mass: dict[str, float] = {}

        def mass_below(link: str) -> float:  # iterative post-order: chains may be MAX_LINKS deep
            stack = [(link, False)]
            while stack:
                name, done = stack.pop()
                if done:
                    subtree_mass[name] = links[name].mass + sum(subtree_mass[c] for c in by_parent.get(name, []))
                elif name not in subtree_mass:
                    stack.append((name, True))
                    stack.extend((c, False) for c in by_parent.get(name, []))
            return subtree_mass[link]

        for j in joints.values():
            if j.type in MOVABLE and mass_below(j.child) <= 0:
                self.fail(f"joint '{_show(j.name)}'", f"moves no mass (its child link '{_show(j.child)}' and "
                          "everything below it are massless), so the mass matrix would be singular; give the "
                          "child link an <inertial> with a mass > 0", j.child)


def _find_package(start: Path, package: str) -> Path | None:
    """ROS's package:// lookup, offline: the nearest folder named `package` at or above
    `start`, else `start`'s subfolder `package` (never a sibling of an ancestor, so that
    ``package://etc/...`` cannot reach the system's folders)."""
    try:
        for folder in (start, *start.parents):
            if folder.name == package:
                return folder
        return start / package if (start / package).is_dir() else None
    except OSError:  # e.g. a name too long for the file system
        return None


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])
