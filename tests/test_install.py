"""The embedded URDF is found after a plain, non-editable install.

Builds a wheel of this checkout (hatchling, no build isolation: no network), checks
that it ships ``prosthand/data/prosthand.urdf``, installs it into a temporary target
folder and imports prosthand from there, in a fresh interpreter started in another
temporary folder. Every subprocess has a timeout; the whole test takes about 3 s
and at most 20 s.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
STEP_TIMEOUT = 20  # s, each subprocess (a hang guard, not a timing assertion)

pytestmark = pytest.mark.skipif(importlib.util.find_spec("hatchling") is None,
                                reason="building the wheel needs hatchling (pip install '.[test]')")


def _run(*args: str, cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    run = subprocess.run(list(args), cwd=cwd, env=env, capture_output=True, text=True, timeout=STEP_TIMEOUT)
    assert run.returncode == 0, run.stderr[-2000:]
    return run


def test_installed_package_finds_its_urdf(tmp_path):
    wheels = tmp_path / "wheels"
    _run(sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "--no-build-isolation", "--no-index",
         "-q", "-w", str(wheels), cwd=tmp_path)
    (wheel,) = wheels.glob("prosthand-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        shipped = archive.read("prosthand/data/prosthand.urdf")
    assert shipped == (REPO / "urdf" / "prosthand.urdf").read_bytes()

    target = tmp_path / "target"
    _run(sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "-q", "--target", str(target), str(wheel),
         cwd=tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    probe = ("import json, prosthand; h = prosthand.load_hand(); "
             "print(json.dumps([prosthand.__file__, str(prosthand.default_urdf_path()), h.nq]))")
    env = {**os.environ, "PYTHONPATH": str(target)}  # ahead of the editable install in site-packages
    package_file, urdf, nq = json.loads(_run(sys.executable, "-c", probe, cwd=elsewhere, env=env).stdout)
    installed = (target / "prosthand").resolve()
    assert Path(package_file).resolve().parent == installed
    assert Path(urdf).resolve() == installed / "data" / "prosthand.urdf"
    assert nq == 14
