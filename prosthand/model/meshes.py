"""The mesh files a URDF names, checked when the hand is loaded (not when a scene is first drawn).

:func:`check_meshes` reads every visual and collision mesh once, so that a missing, empty,
oversized or corrupt file is refused by :func:`~prosthand.model.load_hand` instead of after
a whole simulation, when the scene is written. Each distinct file must be a regular,
non-empty file of at most :data:`MAX_MESH_BYTES` (together at most
:data:`MAX_MESH_TOTAL_BYTES`), and Pinocchio's own mesh loader (coal, through assimp: the
parser :meth:`~prosthand.model.Hand.geometry_model` uses) must read it into triangles whose
vertices are finite. An ``.obj`` must also be UTF-8 text, because the scene embeds it as
text. A URDF without meshes (the embedded hand) costs nothing; the Allegro hand's 11 files
(1.4 MB) take about 0.1 s.
"""

from __future__ import annotations

import os
import stat

import numpy as np
import pinocchio as pin

from ..errors import URDFError
from .urdf import MeshSpec, URDFDescription

__all__ = ["MAX_MESH_BYTES", "MAX_MESH_TOTAL_BYTES", "check_meshes", "loader_message"]

MAX_MESH_BYTES = 64_000_000  # larger mesh files are refused unread (a detailed robot's meshes are < 5 MB each)
MAX_MESH_TOTAL_BYTES = 256_000_000  # the distinct mesh files of one URDF together


def check_meshes(description: URDFDescription) -> None:
    """Check every distinct mesh file of `description` (see the module docstring).

    Raises:
        URDFError: A mesh file is missing, not a regular file, unreadable, empty, too large,
            not UTF-8 (``.obj``) or not a mesh Pinocchio can read; the message names the
            link, the filename as written and the resolved path.
    """
    first: dict[str, MeshSpec] = {}  # resolved path -> the first mesh naming it
    for mesh in description.meshes:
        first.setdefault(str(mesh.path), mesh)
    total = 0
    for mesh in first.values():  # every file's size first: nothing is parsed before all are checked
        total += _file_size(description.path, mesh)
        if total > MAX_MESH_TOTAL_BYTES:
            raise _fail(description.path, mesh, f"brings the URDF's distinct mesh files to {total} bytes; more "
                        f"than {MAX_MESH_TOTAL_BYTES} bytes of meshes are refused")
    loader = pin.coal.MeshLoader()
    for mesh in first.values():
        _parse(description.path, mesh, loader)


def loader_message(exc: Exception) -> str:
    """The useful part of a coal/assimp loader error (its ``message:`` lines, without the hint)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    start = next((k for k, line in enumerate(lines) if line.startswith("message:")), None)
    if start is None:
        return lines[-1] if lines else type(exc).__name__
    kept = [lines[start][len("message:"):].strip()]
    kept += [line for line in lines[start + 1:] if not line.startswith("Hint:")]
    return "; ".join(line for line in kept if line)


def _fail(urdf: str, mesh: MeshSpec, message: str) -> URDFError:
    return URDFError(urdf, f"{mesh.kind} mesh '{mesh.filename}' {message}", element=f"link '{mesh.link}'",
                     value=mesh.filename)


def _file_size(urdf: str, mesh: MeshSpec) -> int:
    try:
        info = os.stat(mesh.path)
    except FileNotFoundError:
        raise _fail(urdf, mesh, f"is missing: no file {mesh.path}") from None
    except OSError as exc:
        raise _fail(urdf, mesh, f"cannot be read ({mesh.path}: {exc.strerror or exc})") from None
    if not stat.S_ISREG(info.st_mode):
        raise _fail(urdf, mesh, f"is not a regular file ({mesh.path})")
    if info.st_size == 0:
        raise _fail(urdf, mesh, f"is empty ({mesh.path}, 0 bytes)")
    if info.st_size > MAX_MESH_BYTES:
        raise _fail(urdf, mesh, f"is {info.st_size} bytes ({mesh.path}); mesh files over {MAX_MESH_BYTES} bytes "
                    "are refused")
    return info.st_size


def _parse(urdf: str, mesh: MeshSpec, loader) -> None:
    try:
        if mesh.path.suffix.lower() == ".obj":
            mesh.path.read_bytes().decode("utf-8")
        model = loader.load(str(mesh.path))
    except UnicodeDecodeError as exc:
        raise _fail(urdf, mesh, f"is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start} of "
                    f"{mesh.path}); an .obj file is text") from None
    except OSError as exc:
        raise _fail(urdf, mesh, f"cannot be read ({mesh.path}: {exc.strerror or exc})") from None
    except (RuntimeError, ValueError) as exc:  # assimp: unknown format, truncated, no triangles
        raise _fail(urdf, mesh, f"is not a mesh Pinocchio can read ({mesh.path}: {loader_message(exc)})") from None
    if model.num_tris == 0:
        raise _fail(urdf, mesh, f"has no triangles ({mesh.path})")
    vertices = np.asarray(model.vertices(), dtype=float)
    if not np.all(np.isfinite(vertices)):
        raise _fail(urdf, mesh, f"has non-finite vertex coordinates ({mesh.path})")
