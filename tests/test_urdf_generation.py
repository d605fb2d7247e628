"""The committed ``urdf/prosthand.urdf`` is exactly ``urdf/generate.py``'s output."""

from __future__ import annotations

import runpy
import subprocess
import sys
from pathlib import Path

import prosthand

URDF_DIR = Path(__file__).resolve().parent.parent / "urdf"
GENERATOR = URDF_DIR / "generate.py"


def test_committed_urdf_equals_the_generators_output():
    generate = runpy.run_path(str(GENERATOR))["generate"]
    committed = (URDF_DIR / "prosthand.urdf").read_text(encoding="utf-8")
    assert generate() == committed, "run `python urdf/generate.py` and commit urdf/prosthand.urdf"


def test_generator_check_option(tmp_path):
    fresh = tmp_path / "prosthand.urdf"
    write = subprocess.run([sys.executable, str(GENERATOR), "--out", str(fresh)], capture_output=True, text=True,
                           timeout=60)
    assert write.returncode == 0 and fresh.read_text(encoding="utf-8") == (URDF_DIR / "prosthand.urdf").read_text(
        encoding="utf-8")
    fresh.write_text(fresh.read_text(encoding="utf-8").replace("0.04", "0.05", 1), encoding="utf-8")
    check = subprocess.run([sys.executable, str(GENERATOR), "--check", "--out", str(fresh)], capture_output=True,
                           text=True, timeout=60)
    assert check.returncode == 1 and "differs" in check.stdout


def test_source_checkout_loads_the_committed_urdf():
    assert prosthand.default_urdf_path().read_bytes() == (URDF_DIR / "prosthand.urdf").read_bytes()
