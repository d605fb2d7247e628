"""URDF validation: the bad-URDF corpus, the command line on it, and a mutation fuzz.

Every file of ``tests/bad_urdfs`` (but ``valid_thumb.urdf``) is the hand's thumb with
one defect; ``expected.toml`` says which case of the validation policy it covers and
what its error message must contain. The fuzz test mutates the hand's URDF text
(deleted attributes, special and swapped numbers, truncations, line edits, flipped
bytes, renamed tags) and proves that ``load_hand`` either succeeds or raises
``URDFError``, never anything else, in a subprocess so that a crash of Pinocchio
fails the test instead of killing pytest. This module is also that subprocess's
script: ``python tests/test_urdf_validation.py --fuzz SEED N``.
"""

from __future__ import annotations

import difflib
import json
import os
import random
import re
import subprocess
import sys
import time
import traceback
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

import prosthand
from prosthand import ProsthandError, URDFError, URDFWarning, load_hand
from prosthand.cli.info import describe
from prosthand.model.urdf import MAX_BYTES, MAX_LINKS, MAX_MOVABLE_JOINTS, parse_urdf, read_urdf

CORPUS = Path(__file__).with_name("bad_urdfs")
VALID = CORPUS / "valid_thumb.urdf"
EXPECTED = tomllib.loads((CORPUS / "expected.toml").read_text(encoding="utf-8"))
HANG_GUARD = 60  # s, a subprocess that takes longer has hung (no validation takes near this)


def _cli() -> list[str]:
    """The installed ``prosthand`` console script (or ``python -m prosthand``)."""
    script = Path(sys.executable).with_name("prosthand")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "prosthand"]


def _load_quietly(path: Path, **kwargs) -> prosthand.Hand:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)
        return load_hand(path, **kwargs)


# the corpus ----------------------------------------------------------------------------------

def test_corpus_is_complete():
    bad = {p.name for p in CORPUS.glob("*.urdf")} - {VALID.name}
    assert bad == set(EXPECTED), "every bad URDF needs an entry in expected.toml, and every entry a file"
    assert len(bad) >= 20


def test_valid_thumb_loads():
    thumb = load_hand(VALID)
    assert thumb.joint_names == ["thumb_mcp", "thumb_ip"]
    assert thumb.digits == {"thumb": (0, 1)}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_urdf_is_refused(name):
    path = CORPUS / name
    with pytest.raises(URDFError) as info:
        _load_quietly(path)
    exc = info.value
    assert isinstance(exc, ValueError) and isinstance(exc, ProsthandError)
    message = str(exc)
    assert exc.path == str(path) and message.startswith(f"{path}: ")
    assert "\n" not in message
    for fragment in EXPECTED[name]["contains"]:
        assert fragment in message, f"{name}: {fragment!r} not in {message!r}"


@pytest.fixture(scope="module")
def cli_runs() -> dict[str, subprocess.CompletedProcess]:
    """``prosthand info --urdf BAD`` for every bad file, two processes at a time (startup dominates)."""
    def run(name: str) -> subprocess.CompletedProcess:
        return subprocess.run([*_cli(), "info", "--urdf", str(CORPUS / name)], capture_output=True, text=True,
                              timeout=HANG_GUARD)

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(zip(sorted(EXPECTED), pool.map(run, sorted(EXPECTED))))


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_urdf_on_the_command_line(name, cli_runs):
    path = CORPUS / name
    run = cli_runs[name]
    assert run.returncode == 2
    assert run.stdout == ""
    lines = run.stderr.splitlines()
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith(f"prosthand info: error: {path}: ")
    assert "Traceback" not in run.stderr
    assert EXPECTED[name]["contains"][0] in lines[0]


def test_lenient_inertia_accepts_the_triangle_inequality_with_a_warning():
    with pytest.warns(URDFWarning, match="triangle inequality"):
        thumb = load_hand(CORPUS / "triangle_inequality.urdf", lenient_inertia=True)
    assert np.all(np.linalg.eigvalsh(thumb.mass_matrix(thumb.neutral())) > 0)
    for name in ("indefinite_inertia.urdf", "negative_mass.urdf"):  # never accepted
        with pytest.raises(URDFError):
            load_hand(CORPUS / name, lenient_inertia=True)


# what Pinocchio reads is what was checked -----------------------------------------------------

def _variant(tmp_path: Path, *edits: tuple[str, str]) -> Path:
    text = VALID.read_text(encoding="utf-8")
    for old, new in edits:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / "variant.urdf"
    path.write_text(text, encoding="utf-8")
    return path


def test_pinocchio_reads_the_checked_numbers(tmp_path, capfd):
    # urdfdom rejects ' 0.0145' (and then keeps the link massless), reads <axis/> as a zero axis
    # and keeps an unnormalised one: the canonical text leaves it nothing to interpret.
    path = _variant(tmp_path, ('<mass value="0.01457698991265664"/>', '<mass value=" 0.0145 "/>'),
                    ('<axis xyz="0 0 1"/>', '<axis/>'), ('<axis xyz="0 0 1"/>', '<axis xyz="0 0 2"/>'),
                    ('</joint>', '<calibration rising="not a number"/><safety_controller k_velocity="x"/></joint>'),
                    ('</robot>', '<gazebo reference="palm"><anything/></gazebo></robot>'))
    thumb = load_hand(path)
    assert capfd.readouterr().err == ""  # urdfdom complained about nothing on the C stderr
    assert thumb.model.inertias[1].mass == 0.0145
    for k, expected in enumerate(([1.0, 0, 0], [0, 0, 1.0])):
        joint = thumb.description.joints[thumb.joint_names[k]]
        np.testing.assert_array_equal(joint.axis, expected)
        axis = thumb.model.joints[k + 1].shortname()
        assert axis == {0: "JointModelRX", 1: "JointModelRZ"}[k]
    for dropped in ("calibration", "safety_controller", "gazebo", "not a number"):
        assert dropped not in thumb.description.xml


def test_undefined_material_warns_and_is_dropped(tmp_path):
    path = _variant(tmp_path, ('<geometry><cylinder', '<material name="Gazebo/Grey"/><geometry><cylinder'))
    with pytest.warns(URDFWarning, match="'Gazebo/Grey' are defined nowhere"):
        thumb = load_hand(path)
    assert "Gazebo/Grey" not in thumb.description.xml


def test_text_input_names_string():
    with pytest.raises(URDFError, match=r"^<string>: .*<mass value=\"nan\">"):
        parse_urdf((CORPUS / "nan_mass.urdf").read_text(encoding="utf-8"))
    assert parse_urdf(VALID.read_bytes()).root == "palm"


def test_unreadable_files(tmp_path):
    with pytest.raises(URDFError, match="missing.urdf: cannot be read"):
        load_hand(tmp_path / "missing.urdf")
    with pytest.raises(URDFError, match="is a folder; expected a regular file"):
        load_hand(tmp_path)
    with pytest.raises(URDFError, match="embedded null byte"):
        load_hand(str(tmp_path / "a\x00b.urdf"))
    with pytest.raises(URDFError, match="expected a file path, got int"):
        load_hand(7)
    big = tmp_path / "big.urdf"
    with open(big, "wb") as f:  # sparse: costs no disk
        f.truncate(MAX_BYTES + 1)
    with pytest.raises(URDFError, match=f"{MAX_BYTES + 1} bytes"):
        load_hand(big)


def test_urdf_fifo_and_growing_file_are_refused(tmp_path, monkeypatch):
    """A FIFO (no writer: open() would block) is refused unopened, in a subprocess guarding a hang; a file
    growing past MAX_BYTES after fstat is read no further than MAX_BYTES + 1 bytes, then refused."""
    fifo = tmp_path / "hand.urdf"
    os.mkfifo(fifo)
    script = ("from prosthand.model.urdf import read_urdf\nfrom prosthand.errors import URDFError\n"
              f"try:\n    read_urdf({str(fifo)!r})\nexcept URDFError as exc:\n    print(exc)")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.stdout.strip() == f"{fifo}: is a FIFO (named pipe); expected a regular file", done.stderr
    growing = tmp_path / "growing.urdf"
    growing.write_bytes(b" " * (MAX_BYTES + 100))
    real_fstat = os.fstat
    monkeypatch.setattr("prosthand._reading.os.fstat",  # fstat saw 10 bytes: the file grew since
                        lambda fd: os.stat_result(tuple(real_fstat(fd))[:6] + (10,) + tuple(real_fstat(fd))[7:]))
    with pytest.raises(URDFError, match=f"growing.urdf: grew over {MAX_BYTES} bytes while read; URDFs over"):
        read_urdf(growing)


def test_too_many_links():
    links = "".join(f'<link name="l{i}"/>' for i in range(MAX_LINKS + 1))
    with pytest.raises(URDFError, match=f"has {MAX_LINKS + 1} links"):
        parse_urdf(f'<robot name="r">{links}</robot>')


def test_package_lookup(tmp_path):
    def thumb_with_mesh(folder: Path, filename: str) -> Path:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "thumb.urdf"
        path.write_text(VALID.read_text(encoding="utf-8").replace(
            '<cylinder radius="0.01" length="0.04"/>', f'<mesh filename="{filename}"/>'), encoding="utf-8")
        return path

    # ROS layout: the package is a folder above the URDF
    urdf = thumb_with_mesh(tmp_path / "my_hand" / "urdf", "package://my_hand/meshes/finger.stl")
    (mesh,) = read_urdf(urdf).meshes  # the lookup alone: load_hand would also refuse the missing file
    assert mesh.path == (tmp_path / "my_hand" / "meshes" / "finger.stl").resolve()
    # the package is a subfolder of the URDF's folder
    (tmp_path / "flat" / "parts").mkdir(parents=True)
    (mesh,) = read_urdf(thumb_with_mesh(tmp_path / "flat", "package://parts/finger.stl")).meshes
    assert mesh.path == (tmp_path / "flat" / "parts" / "finger.stl").resolve()
    # a sibling of an ancestor is not a package of this URDF
    (tmp_path / "elsewhere").mkdir()
    with pytest.raises(URDFError, match="package 'elsewhere' is neither"):
        load_hand(thumb_with_mesh(tmp_path / "deep" / "urdf", "package://elsewhere/finger.stl"))
    # a symbolic link inside the folder that points out of it
    inside = tmp_path / "linked"
    inside.mkdir()
    os.symlink("/etc/hostname", inside / "finger.stl")
    with pytest.raises(URDFError, match="leaves the URDF's folder"):
        load_hand(thumb_with_mesh(inside, "finger.stl"))
    with pytest.raises(URDFError, match="is not a package name"):
        load_hand(thumb_with_mesh(tmp_path / "long", "package://" + "p" * 300 + "/finger.stl"))


# the fuzz --------------------------------------------------------------------------------------

FUZZ_SEED, FUZZ_CASES = 20110505, 600
SPECIAL_NUMBERS = ("nan", "-inf", "inf", "1e400", "-1e400", "-1", "0", "-0", "", "abc", "1e-320", "1e300",
                   "1_0", " 0.5 ", "0x10", "１", "3.", ".5", "+2", "1e", "--1", "1 2", "-1e-300")
RENAMES = (("revolute", "continuous"), ("revolute", "prismatic"), ("revolute", "fixed"), ("fixed", "revolute"),
           ("revolute", "floating"), ("<link", "<joint"), ("<parent", "<child"), ("<child", "<parent"),
           ("_distal", "_proximal"), ("_proximal", "_middle"), ("<inertial", "<visual"), ("<mass", "<masss"),
           ("cylinder", "mesh"), ("cylinder", "sphere"), ("box", "cylinder"), ("visual", "collision"),
           ("ixx", "iyy"), ("xyz", "rpy"), ("<limit", "<dynamics"), ("palm", "thumb_tip"), ("robot", "model"),
           ("<axis", "<origin"), ("lower", "upper"), ('radius="0.01"', 'filename="../x.stl"'))
JUNK = ("<!DOCTYPE r>", "&amp;", "&lol;", "<", "]]>", "<![CDATA[x]]>", "\x00", "<?pi x?>", "<link/>",
        '<link name="palm"/>', '<joint name="j" type="fixed"><parent link="palm"/><child link="palm"/></joint>',
        '<mimic joint="thumb_mcp"/>', "<inertial/>", '<mass value="1"/>', "\u00e9", "\ufeff")


def _mutate(text: str, rng: random.Random) -> tuple[bytes, list[str]]:
    """One to three random edits of `text`; returns the bytes and what was done."""
    done = []
    data = None
    for _ in range(rng.randint(1, 3)):
        op = rng.choice(("delete_attribute", "special_number", "special_number", "swap_numbers", "truncate",
                         "delete_line", "duplicate_line", "swap_lines", "rename", "junk", "flip_byte"))
        numbers = list(re.finditer(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", text))
        attributes = list(re.finditer(r'\s[a-z_]+="[^"]*"', text))
        lines = text.splitlines(keepends=True)
        if (op == "delete_attribute" and not attributes) or (op.endswith("_number") and len(numbers) < 1) \
                or (op == "swap_numbers" and len(numbers) < 2) or (op.endswith("_lines") and len(lines) < 2):
            op = "truncate"  # what is left is too short for the edit
        if op == "delete_attribute":
            m = rng.choice(attributes)
            text = text[:m.start()] + text[m.end():]
        elif op == "special_number":
            m = rng.choice(numbers)
            text = text[:m.start()] + rng.choice(SPECIAL_NUMBERS) + text[m.end():]
        elif op == "swap_numbers":
            a, b = sorted(rng.sample(numbers, 2), key=lambda m: m.start())
            text = text[:a.start()] + b.group() + text[a.end():b.start()] + a.group() + text[b.end():]
        elif op == "truncate":
            text = text[:rng.randrange(max(1, len(text)))]
        elif op == "delete_line" and lines:
            del lines[rng.randrange(len(lines))]
            text = "".join(lines)
        elif op == "duplicate_line" and lines:
            k = rng.randrange(len(lines))
            lines.insert(k, lines[k])
            text = "".join(lines)
        elif op == "swap_lines":
            i, j = rng.sample(range(len(lines)), 2)
            lines[i], lines[j] = lines[j], lines[i]
            text = "".join(lines)
        elif op == "rename":
            old, new = rng.choice(RENAMES)
            spots = [m.start() for m in re.finditer(re.escape(old), text)]
            if spots:
                k = rng.choice(spots)
                text = text[:k] + new + text[k + len(old):]
        elif op == "junk":
            k = rng.choice([m.start() for m in re.finditer("<", text)] or [0])
            text = text[:k] + rng.choice(JUNK) + text[k:]
        elif op == "flip_byte":
            data = bytearray(text.encode("utf-8"))
            data[rng.randrange(len(data))] = rng.randrange(256)
            data = bytes(data)
        done.append(op)
        if data is not None:  # bytes may no longer be text: stop editing
            break
        if not text:
            text = " "
    return (data if data is not None else text.encode("utf-8")), done


def _chain(links: int, movable: int) -> bytes:
    """A serial chain of `links` links whose first `movable` joints are revolute, the others fixed."""
    parts = ['<robot name="chain"><link name="l0"/>']
    for i in range(1, links):
        kind = "revolute" if i <= movable else "fixed"
        parts.append(f'<link name="l{i}"><inertial><origin xyz="0.01 0 0"/><mass value="0.01"/>'
                     f'<inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>'
                     f'<joint name="j{i}" type="{kind}"><parent link="l{i - 1}"/><child link="l{i}"/>'
                     '<origin xyz="0.01 0 0"/><axis xyz="0 0 1"/>'
                     '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')
    return ("".join(parts) + "</robot>").encode()


def _adversarial() -> list[tuple[str, bytes]]:
    """Large or deep inputs, the worst cases for time, memory and recursion."""
    fill = MAX_BYTES - 1000
    return [
        ("chain of MAX_MOVABLE_JOINTS revolute joints (valid)", _chain(MAX_MOVABLE_JOINTS + 1, MAX_MOVABLE_JOINTS)),
        ("chain of MAX_MOVABLE_JOINTS + 1 revolute joints", _chain(MAX_MOVABLE_JOINTS + 2, MAX_MOVABLE_JOINTS + 1)),
        ("chain of MAX_LINKS links, one revolute joint (valid)", _chain(MAX_LINKS, 1)),
        ("MAX_LINKS + 1 joints", b'<robot name="r"><link name="a"/>'
         + b'<joint name="j" type="fixed"><parent link="a"/><child link="a"/></joint>' * (MAX_LINKS + 1)
         + b"</robot>"),
        ("deep nesting", b'<robot name="r">' + b"<a>" * (fill // 7) + b"</a>" * (fill // 7) + b"</robot>"),
        ("4 MB attribute", b'<robot name="r"><link name="' + b"x" * fill + b'"/></robot>'),
        ("4 MB of digits", b'<robot name="r"><link name="a"><inertial><mass value="' + b"1" * fill + b'"/>'
         b'</inertial></link></robot>'),
    ]


def _exercise(hand: prosthand.Hand) -> None:
    """Run every kind of query once, so that a loaded model that crashes Pinocchio is found,
    and check that Pinocchio holds the mass that was validated."""
    validated = sum(link.mass for link in hand.description.links.values())
    built = sum(inertia.mass for inertia in hand.model.inertias)  # fixed links merge into their parent
    assert abs(built - validated) <= 1e-9 * validated, (built, validated)
    q = np.clip(hand.neutral(), hand.lower, hand.upper)
    v = np.ones(hand.nv)
    hand.mass_matrix(q)
    hand.coriolis_matrix(q, v)
    hand.inverse_dynamics(q, v, v)
    hand.forward_dynamics(q, v, v)
    hand.slotine_li_regressor(q, v, v, v)
    hand.fingertip_positions(q)
    hand.potential_energy(q)
    json.dumps(describe(hand))
    for name in hand.digits:
        hand.digit(name).mass_matrix(q[list(hand.digits[name])])


def fuzz(seed: int, n: int, folder: Path) -> dict:
    """Load `n` seeded mutations of the hand's URDF and the adversarial inputs; a summary."""
    base = prosthand.default_urdf_path().read_text(encoding="utf-8")
    rng = random.Random(seed)
    cases = []
    for _ in range(n):
        data, ops = _mutate(base, rng)
        cases.append((" ".join(ops), data))
    cases += _adversarial()
    summary = {"cases": len(cases), "loaded": 0, "refused": 0, "other": [], "slowest": (0.0, "")}
    path = folder / "mutant.urdf"
    for label, data in cases:
        path.write_bytes(data)
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", RuntimeWarning)  # numpy overflow: a gap in validation
                warnings.simplefilter("ignore", URDFWarning)
                hand = load_hand(path)
                summary["loaded"] += 1
                _exercise(hand)
        except URDFError:
            summary["refused"] += 1
        except Exception:
            diff = difflib.unified_diff(base.splitlines(), data.decode("utf-8", "replace").splitlines(), n=0,
                                        lineterm="")
            summary["other"].append([label, "\n".join(list(diff)[:30]), traceback.format_exc()])
        elapsed = time.perf_counter() - start
        if elapsed > summary["slowest"][0]:
            summary["slowest"] = (elapsed, label)
    return summary


def test_fuzz_only_urdf_errors(tmp_path):
    run = subprocess.run([sys.executable, __file__, "--fuzz", str(FUZZ_SEED), str(FUZZ_CASES), str(tmp_path)],
                         capture_output=True, text=True, timeout=HANG_GUARD)
    assert run.returncode == 0, f"the fuzz process died (status {run.returncode}): {run.stderr[-3000:]}"
    assert run.stderr == ""  # nothing printed by urdfdom: Pinocchio never met text it could not read
    summary = json.loads(run.stdout)
    assert summary["other"] == [], json.dumps(summary["other"][:3], indent=1)
    assert summary["cases"] == FUZZ_CASES + len(_adversarial())
    assert summary["loaded"] > 30 and summary["refused"] > 300  # both outcomes are exercised
    print(f"fuzz: {summary['cases']} cases, {summary['loaded']} loaded, {summary['refused']} refused; "
          f"slowest {summary['slowest'][0]:.3f} s ({summary['slowest'][1]})")


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--fuzz":
        print(json.dumps(fuzz(int(sys.argv[2]), int(sys.argv[3]), Path(sys.argv[4]))))
    else:
        sys.exit("usage: python tests/test_urdf_validation.py --fuzz SEED N FOLDER")
