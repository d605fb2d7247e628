"""Nothing lost, nothing mixed: output folders, atomic writes, signals and the CLI's one-line failures.

Each test builds its own hostile input: a decoy file, a changed output, a sub-folder named like an
output, a full disk, a FIFO, a device node, a second run, a killed subprocess.
"""

from __future__ import annotations

import csv
import errno
import hashlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import prosthand.run_folder as run_folder_module
from prosthand import _files
from prosthand.cli import main
from prosthand.errors import InputError, OutputError
from prosthand.run_folder import PREVIOUS, RECORD, RunFolder, is_complete, read_record
from prosthand.simulation import SimulationResult

FAST = ["--duration", "0.3", "--quiet", "--controller", "pd"]  # a run of a few tenths of a second, every file


def _simulate(args, capsys):
    code = main(["simulate", *FAST, *args])
    out, err = capsys.readouterr()
    return code, out, err


def _digests(folder: Path) -> dict[str, str]:
    """Every file under `folder` (relative path -> SHA-256)."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _command(*args: str) -> list[str]:
    return [sys.executable, "-m", "prosthand", *args]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A folder holding one complete run (made once; tests copy it)."""
    out = tmp_path_factory.mktemp("finished") / "out"
    assert main(["simulate", *FAST, "--out", str(out)]) == 0
    return out


@pytest.fixture
def previous(finished, tmp_path):
    """A private copy of a complete run's folder, and its files' digests."""
    out = tmp_path / "out"
    out.mkdir()
    for p in finished.iterdir():
        (out / p.name).write_bytes(p.read_bytes())
    return out, _digests(out)


# 1. only what prosthand wrote is removed or replaced ------------------------------------------------
def test_a_users_files_with_output_like_names_survive_runs(previous, capsys):
    out, _ = previous
    decoys = {"errors_2024_lab_measurements.png": b"lab data", "angles_of_attack.png": b"wing",
              "results_old.csv": b"1,2\n", "notes.txt": b"keep me"}
    for name, data in decoys.items():
        (out / name).write_bytes(data)
    for _ in range(2):
        code, _, err = _simulate(["--out", str(out)], capsys)
        assert code == 0, err
    assert all((out / name).read_bytes() == data for name, data in decoys.items())
    assert is_complete(out) and not (out / PREVIOUS).exists()


@pytest.mark.parametrize("name", ["results.csv", "summary.json", "scene.html", "torques.png"])
def test_a_users_file_at_an_output_name_is_refused_and_left_alone(tmp_path, capsys, name):
    out = tmp_path / "mine"
    out.mkdir()
    (out / name).write_bytes(b"a user's own file")
    code, _, err = _simulate(["--out", str(out)], capsys)
    assert code == 2 and err.count("\n") == 1 and name in err and "not written by prosthand" in err
    assert [p.name for p in out.iterdir()] == [name] and (out / name).read_bytes() == b"a user's own file"


def test_an_output_changed_after_the_run_is_not_replaced(previous, capsys):
    out, before = previous
    with open(out / "results.csv", "a") as stream:
        stream.write("# my annotation\n")
    changed = _digests(out)
    code, _, err = _simulate(["--out", str(out)], capsys)
    assert code == 2 and "results.csv was changed after prosthand wrote it" in err
    assert _digests(out) == changed != before


def test_a_foreign_record_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / RECORD).write_text('{"my": "own json"}')
    code, _, err = _simulate(["--out", str(out)], capsys)
    assert code == 2 and "is not a prosthand run record" in err and _digests(out) == {RECORD: _digests(out)[RECORD]}


# 2. checked before anything is removed; a fault's results are kept ----------------------------------
def test_a_subfolder_named_like_an_output_keeps_the_previous_run(previous, capsys):
    out, before = previous
    (out / "scene.html").unlink()  # a record's file the user removed, then a folder put in its place
    (out / "scene.html").mkdir()
    del before["scene.html"]
    code, _, err = _simulate(["--out", str(out)], capsys)
    assert code == 2 and "scene.html is a folder" in err
    assert _digests(out) == before


@pytest.mark.parametrize("args,key", [(["--mass-scale", "pinky=3"], "pinky"),
                                      (["--config", "PLAN"], "plan.pinky")])
def test_a_bad_name_for_this_hand_is_refused_before_the_folder_is_touched(previous, capsys, tmp_path, args, key):
    out, before = previous
    plan = tmp_path / "plan.toml"
    plan.write_text("[plan.pinky]\nend = [0.02, 0.06]\n")
    code, _, err = _simulate(["--out", str(out), *[str(plan) if a == "PLAN" else a for a in args]], capsys)
    assert code == 2 and key in err and err.count("\n") == 1
    assert _digests(out) == before and is_complete(out)


def test_too_little_free_space_keeps_the_previous_run(previous, capsys, monkeypatch):
    out, before = previous
    monkeypatch.setattr(run_folder_module.shutil, "disk_usage", lambda path: type("U", (), {"free": 1000})())
    code, _, err = _simulate(["--out", str(out)], capsys)
    assert code == 2 and "MB free" in err and err.count("\n") == 1
    assert _digests(out) == before


def test_an_unwritable_folder_keeps_the_previous_run(previous, capsys, monkeypatch):
    out, before = previous
    real_open = os.open

    def read_only(path, flags, *args):  # a read-only file system (root ignores permission bits)
        if flags & os.O_CREAT:
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        return real_open(path, flags, *args)

    monkeypatch.setattr(_files.os, "open", read_only)
    code, _, err = _simulate(["--out", str(out)], capsys)
    assert code == 2 and "Read-only file system" in err
    assert _digests(out) == before


def test_a_full_disk_while_writing_keeps_both_runs(previous, capsys, monkeypatch):
    out, before = previous
    import prosthand.visualization.export as export

    def full(path, data):
        raise OutputError(f"{path}: cannot write (No space left on device)")

    monkeypatch.setattr(export, "write_atomic", full)
    code, _, err = _simulate(["--out", str(out)], capsys)
    assert code == 2 and "No space left" in err
    record = read_record(out)
    assert record["status"] == "failed" and "No space left" in record["reason"]
    assert {p.name for p in (out / PREVIOUS).iterdir()} == set(before) and not is_complete(out)
    assert {f"{PREVIOUS}/{k}": v for k, v in before.items() if k != RECORD}.items() <= _digests(out).items()
    SimulationResult.load(out / "results.npz")  # the finished simulation's results were written first
    monkeypatch.undo()
    code, _, err = _simulate(["--out", str(out)], capsys)  # a later run cleans up both
    assert code == 0 and is_complete(out) and not (out / PREVIOUS).exists(), err


def test_a_fault_keeps_the_partial_results_and_the_previous_run(previous, tmp_path, capsys):
    out, before = previous
    cfg = tmp_path / "explode.toml"
    cfg.write_text('controller = "pd"\n[gains]\nKp = 0.5\n[simulation]\nmax_speed = 5.0\nduration = 2.0\n')
    code = main(["simulate", "--quiet", "--config", str(cfg), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "results_partial.npz" in err and str(out / PREVIOUS) in err
    assert 0 < SimulationResult.load(out / "results_partial.npz").t[-1] < 2.0
    assert read_record(out)["status"] == "failed" and not (out / "summary.json").exists()
    assert _digests(out / PREVIOUS) == {k: v for k, v in before.items() if k != RECORD} | {
        RECORD: _digests(out / PREVIOUS)[RECORD]}
    code, _, _ = _simulate(["--out", str(out)], capsys)  # the next run removes the failed one's files
    assert code == 0 and not (out / "results_partial.npz").exists() and not (out / PREVIOUS).exists()


# 3. a killed run never reads as finished; 4. one run at a time; 6. SIGTERM ----------------------------
def _start_and_wait_running(out: Path, *extra: str) -> subprocess.Popen:
    """A `prosthand simulate` subprocess, returned once its record says it is running (the old run set aside)."""
    slow = out.parent / "slow.toml"  # a tighter tolerance: seconds of simulation, so the signal lands in it
    slow.write_text("[simulation]\ntolerance = 1e-6\n")
    proc = subprocess.Popen(_command("simulate", "--quiet", "--duration", "20", "--config", str(slow), *extra,
                                     "--out", str(out)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            record = read_record(out)
        except OutputError:  # pragma: no cover - the record is replaced atomically: never partial
            record = None
        if record and record["status"] == "running" and record["pid"] == proc.pid:
            return proc
        time.sleep(0.002)
    proc.kill()
    pytest.fail(f"the run never started: {proc.communicate()[1]}")


@pytest.mark.parametrize("sig,status,line", [(signal.SIGKILL, -9, None), (signal.SIGTERM, 143, "terminated"),
                                             (signal.SIGINT, 130, "interrupted")])
def test_a_killed_run_leaves_no_folder_that_reads_as_finished(previous, capsys, sig, status, line):
    out, before = previous
    proc = _start_and_wait_running(out)
    status_lines = [l for l in open(f"/proc/{proc.pid}/status") if l.startswith(("SigBlk", "SigIgn", "SigCgt"))]
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip(f"the run finished before the signal arrived: {err} {status_lines}")  # pragma: no cover - it simulates for seconds
    assert proc.returncode == status and "Traceback" not in err, (err, status_lines)
    if line:
        assert err.count("\n") == 1 and line in err
    assert not is_complete(out) and not (out / "summary.json").exists()
    assert read_record(out)["status"] == ("running" if sig == signal.SIGKILL else "interrupted")
    kept = _digests(out / PREVIOUS)
    assert all(kept[k] == v for k, v in before.items() if k != RECORD), "the previous run was changed"
    if sig != signal.SIGKILL:
        assert not list(out.glob(".*.tmp")), "temporary files left behind"
    code, _, err = _simulate(["--out", str(out)], capsys)  # the next run takes the folder over
    assert code == 0, err
    assert is_complete(out) and not (out / PREVIOUS).exists() and not list(out.glob(".*.tmp"))


def test_a_busy_folder_is_refused(previous, capsys):
    out, _ = previous
    proc = _start_and_wait_running(out, "--controller", "computed-torque")
    code, _, err = _simulate(["--out", str(out)], capsys)
    _, proc_err = proc.communicate(timeout=300)
    assert code == 2 and "is in use by another prosthand run" in err and f"pid {proc.pid}" in err
    assert proc.returncode == 0, proc_err
    assert json.loads((out / "summary.json").read_text())["controller"] == "computed-torque" and is_complete(out)


def test_the_lock_is_released_when_the_block_ends(tmp_path):
    with RunFolder(tmp_path / "a", ["x.txt"], command="test") as folder:
        with pytest.raises(OutputError, match="in use by another prosthand run"):
            RunFolder(tmp_path / "a", ["x.txt"], command="test").__enter__()
        folder.write("x.txt", b"1")
        folder.complete()
    with RunFolder(tmp_path / "a", ["x.txt"], command="test") as folder:
        assert (tmp_path / "a" / PREVIOUS / "x.txt").read_bytes() == b"1"
    assert read_record(tmp_path / "a")["status"] == "failed"  # left without complete()



def test_recording_files_at_once_is_recording_them_one_by_one(tmp_path):
    """record_all (one rewrite of the record, as the plots are recorded) leaves the record that record() file by
    file would: each file's size and SHA-256 (computed here), in order, a re-written file recorded once, at its end."""
    names = ["a.png", "b.png", "c.png"]
    records = []
    for mode in ("one by one", "at once"):
        with RunFolder(tmp_path / mode, names, command="test") as folder:
            for k, name in enumerate(names):
                (folder.folder / name).write_bytes(bytes([k]) * (100 + k))
            if mode == "one by one":
                for name in [*names, "a.png"]:
                    folder.record(name)
            else:
                assert folder.record_all([*names, "a.png"]) == [folder.folder / n for n in [*names, "a.png"]]
            folder.complete()
        records.append(read_record(tmp_path / mode)["files"])
    expected = [{"name": n, "bytes": 100 + k, "sha256": hashlib.sha256(bytes([k]) * (100 + k)).hexdigest()}
                for k, n in enumerate(names)]
    assert records[0] == records[1] == [*expected[1:], expected[0]]

# 5. only regular files are replaced ---------------------------------------------------------------------
def test_write_atomic_never_replaces_links_fifos_devices_or_folders(tmp_path):
    real = tmp_path / "real.html"
    real.write_bytes(b"kept")
    link = tmp_path / "link.html"
    link.symlink_to(real)
    fifo = tmp_path / "fifo.html"
    os.mkfifo(fifo)
    targets = {link: "a symbolic link", fifo: "a FIFO (named pipe)", tmp_path: "a folder"}
    if os.geteuid() == 0:  # a device node like /dev/null (made here, not the real one)
        device = tmp_path / "null"
        os.mknod(device, 0o666 | 0o020000, os.makedev(1, 3))
        targets[device] = "a character device"
    for target, kind in targets.items():
        with pytest.raises(OutputError, match=re.escape(f"is {kind}, not a regular file")):
            _files.write_atomic(target, b"new")
    assert link.is_symlink() and real.read_bytes() == b"kept" and fifo.is_fifo()
    assert not list(tmp_path.glob(".*.tmp"))


def test_scene_refuses_dev_null_before_any_work(tmp_path, capsys):
    fifo = tmp_path / "out.html"
    os.mkfifo(fifo)
    assert main(["scene", "--out", str(fifo)]) == 2
    assert "is a FIFO (named pipe), not a regular file" in capsys.readouterr().err and fifo.is_fifo()
    link = tmp_path / "stdout.html"
    link.symlink_to("/dev/stdout")
    assert main(["scene", "--out", str(link)]) == 2 and link.is_symlink()


# 6. stale temporaries ---------------------------------------------------------------------------------------
def test_stale_temporaries_of_dead_writers_are_removed(tmp_path):
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()  # a process id that is gone
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        dead = tmp_path / f".results.npz.{child.pid}-0123456789ab.tmp"
        alive = tmp_path / f".results.npz.{sleeper.pid}-0123456789ab.tmp"
        other = tmp_path / f".scene.html.{child.pid}-0123456789ab.tmp"
        mine = tmp_path / ".results.npz.backup"
        for p in (dead, alive, other, mine):
            p.write_bytes(b"partial")
        _files.write_atomic(tmp_path / "results.npz", b"whole")
        assert not dead.exists() and alive.exists() and other.exists() and mine.exists()
        assert (tmp_path / "results.npz").read_bytes() == b"whole"
        with RunFolder(tmp_path, ["other.txt"], command="test"):  # a run cleans every name
            assert not other.exists() and alive.exists() and mine.exists()
    finally:
        sleeper.kill()
        sleeper.wait()


def test_a_write_killed_midway_leaves_a_temporary_the_next_write_removes(tmp_path):
    code = (f"import os, signal, prosthand._files as f\n"
            f"real = os.replace\n"
            f"os.replace = lambda *a: os.kill(os.getpid(), signal.SIGKILL)\n"
            f"f.write_atomic({str(tmp_path / 'a.bin')!r}, b'x' * 1000)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120)
    assert proc.returncode == -9
    assert len(list(tmp_path.glob(".a.bin.*.tmp"))) == 1
    _files.write_atomic(tmp_path / "a.bin", b"whole")
    assert not list(tmp_path.glob(".*.tmp")) and (tmp_path / "a.bin").read_bytes() == b"whole"


# 14. joint names that CSV must quote ---------------------------------------------------------------------
def test_csv_header_quotes_names_with_commas_quotes_and_newlines(tmp_path):
    names = ["plain", "with,comma", 'with"quote', "with\nnewline"]
    rng = np.random.default_rng(3)
    n = 4
    arrays = {k: rng.normal(size=(n, len(names))) for k in ("q", "v", "q_desired", "q_dot_desired", "tau")}
    result = SimulationResult(t=np.arange(n) * 0.1, state=np.zeros((n, 0)), joint_names=names,
                              digits={"d": (0, 1, 2, 3)}, state_names=[], **arrays)
    with open(result.to_csv(tmp_path / "r.csv"), newline="") as stream:
        rows = [row for row in csv.reader(stream) if not row[0].startswith("# ")]  # the run's description
    kinds = ("q_rad", "q_desired_rad", "q_dot_rad_s", "q_dot_desired_rad_s", "error_rad", "tau_Nm")
    assert rows[0] == ["t_s"] + [f"{k}_{n}" for k in kinds for n in names]
    table = np.array(rows[1:], dtype=float)
    np.testing.assert_allclose(table[:, 1:5], arrays["q"], rtol=1e-9)
    np.testing.assert_allclose(table[:, -4:], arrays["tau"], rtol=1e-9)


# 16. a long run never fails on its scene ----------------------------------------------------------------------
def test_a_long_runs_scene_is_thinned_not_refused(hand, tmp_path):
    from prosthand.outputs import SCENE_FPS, scene_fps
    from prosthand.visualization import MAX_FRAMES, export_scene

    t = np.linspace(0.0, 700.0, 3501)
    q = np.zeros((t.size, hand.nq))
    with pytest.raises(InputError, match="frames"):
        export_scene(hand, tmp_path / "s.html", trajectory=(t, q), fps=SCENE_FPS)  # the limit is real
    fps = scene_fps(700.0)
    assert fps < SCENE_FPS and scene_fps(20.0) == SCENE_FPS
    page = export_scene(hand, tmp_path / "s.html", trajectory=(t, q), fps=fps)
    assert page.stat().st_size > 0 and math.floor(700.0 * fps) + 2 <= MAX_FRAMES


# 17, 18. arguments and the CLI's one-line failures -------------------------------------------------------------
@pytest.mark.parametrize("args,message", [
    (["--duration", "1_0"], "expected a decimal number"),
    (["--duration", "inf"], "expected a decimal number"),
    (["--duration", " 2"], "expected a decimal number"),
    (["--seed", "1_0"], "expected an integer >= 0"),
    (["--mass-scale", "1e999"], "too large"),
])
def test_numbers_python_reads_but_nobody_means_are_refused(args, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--no-files", *args])
    assert exc.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize("out,message", [("", "expected a non-empty path"), ("~", "no shell expanded"),
                                          ("~/x", "no shell expanded")])
def test_empty_and_unexpanded_output_paths_are_refused(out, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, err = _simulate(["--out", out], capsys)
    assert code == 2 and message in err and not list(tmp_path.iterdir())
    assert main(["scene", "--out", out]) == 2 and message in capsys.readouterr().err


def test_api_errors_for_none_paths_and_hands(hand):
    from prosthand.visualization import export_scene

    with pytest.raises(InputError, match="path"):
        export_scene(hand, None)
    with pytest.raises(InputError, match="expected a prosthand Hand"):
        export_scene(None, "x.html")


def test_closed_pipe_and_full_disk_are_one_line_or_silent():
    piped = subprocess.run(f"{sys.executable} -m prosthand info | head -c 1", shell=True, capture_output=True,
                           text=True, timeout=120)
    assert piped.stderr == "" and len(piped.stdout) == 1
    with open("/dev/full", "w") as full:
        proc = subprocess.run(_command("info"), stdout=full, stderr=subprocess.PIPE, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "No space left on device" in proc.stderr


# "started" once the package's own __init__ (its exceptions: a millisecond) is imported: the console script's
# entry point is a module of the package, so that import precedes any handling; the entry point's covers the rest.
_STARTED = ("import sys, prosthand; sys.stderr.write('started\\n'); sys.stderr.flush(); "
            "sys.argv = ['prosthand', 'simulate', '--no-files', '--quiet']; "
            "from prosthand._entry import main; sys.exit(main())")


@pytest.mark.parametrize("delay", [0.02, 0.06, 0.15, 0.3])
def test_ctrl_c_during_start_up_is_one_line(delay):
    """SIGINT at several moments after the interpreter started (numpy and Pinocchio loading, then running)."""
    proc = subprocess.Popen([sys.executable, "-c", _STARTED], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stderr.readline() == "started\n"
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert "Traceback" not in err and proc.returncode in (130, 0), err
    if proc.returncode == 130:
        assert err.strip().endswith("interrupted") and err.count("\n") == 1, err


# what the adversarial review found: records, copies, kills while writing --------------------------------
def _record_with(folder: Path, status: str, files: list[dict], previous: dict | None = None) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / RECORD).write_text(json.dumps({"format": "prosthand-run/1", "command": "simulate", "status": status,
                                             "files": files, "previous": previous}))


def _entry(name: str, path: Path) -> dict:
    data = path.read_bytes()
    return {"name": name, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


@pytest.mark.parametrize("status", ["failed", "complete", "starting"])
@pytest.mark.parametrize("form", ["../victim.txt", "ABSOLUTE", "sub/victim.txt"])
def test_a_record_naming_files_outside_its_folder_is_refused(tmp_path, capsys, status, form):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "out"
    name = str(victim) if form == "ABSOLUTE" else form
    (out / "sub").mkdir(parents=True)
    (out / "sub" / "victim.txt").write_text("precious")
    entry = _entry(name, victim)
    if status == "starting":
        _record_with(out, status, [], previous={"files": [entry]})
    else:
        _record_with(out, status, [entry])
    code, _, err = _simulate(["--out", str(out)], capsys)
    assert code == 2 and "not a prosthand run record" in err and err.count("\n") == 1
    assert victim.read_text() == "precious" and (out / "sub" / "victim.txt").read_text() == "precious"


@pytest.mark.parametrize("files", [[1], [{}], [{"name": 5}], [{"name": "a\u0000b", "bytes": 1, "sha256": "0" * 64}],
                                   [{"name": "x.png", "bytes": 1, "sha256": "0" * 64}] * 2, "all"])
def test_malformed_records_are_one_line_refusals(tmp_path, capsys, files):
    out = tmp_path / "out"
    _record_with(out, "failed", files)
    code, _, err = _simulate(["--out", str(out)], capsys)
    assert code == 2 and "not a prosthand run record" in err and err.count("\n") == 1


def _killed(folder: Path, planned: list[str], write: dict[str, bytes] | None = None) -> None:
    """A run that set the previous one aside, wrote `write` without recording it, and was killed (no __exit__)."""
    run = RunFolder(folder, planned, command="test").__enter__()
    for name, data in (write or {}).items():
        (folder / name).write_bytes(data)
    run._release_lock()  # what the kernel does when the process dies


def test_a_users_copy_of_a_previous_runs_file_is_never_taken(tmp_path):
    out = tmp_path / "out"
    with RunFolder(out, ["a.txt", "b.txt"], command="test") as run:
        run.write("a.txt", b"A")
        run.write("b.txt", b"B")
        run.complete()
    _killed(out, ["a.txt"])  # b.txt is set aside with a.txt; the killed run never plans b.txt
    (out / "b.txt").write_bytes((out / PREVIOUS / "b.txt").read_bytes())  # the user copies it back
    with RunFolder(out, ["a.txt"], command="test") as run:
        run.write("a.txt", b"A2")
        run.complete()
    assert (out / "b.txt").read_bytes() == b"B" and not (out / PREVIOUS).exists()


def test_files_a_killed_run_wrote_but_never_recorded_are_taken_over(tmp_path):
    out = tmp_path / "out"
    with RunFolder(out, ["a.png", "b.png"], command="test") as run:
        run.write("a.png", b"old")
        run.complete()
    _killed(out, ["a.png", "b.png"], write={"a.png": b"half", "b.png": b"written"})
    with RunFolder(out, ["a.png", "b.png"], command="test") as run:  # not refused as foreign
        assert not (out / "b.png").exists() and (out / PREVIOUS / "a.png").read_bytes() == b"old"
        run.write("a.png", b"new")
        run.complete()
    assert (out / "a.png").read_bytes() == b"new" and not (out / PREVIOUS).exists()


def test_a_users_file_named_like_the_previous_runs_record_is_not_deleted(tmp_path):
    out = tmp_path / "out"
    for _ in range(2):
        with RunFolder(out, ["a.txt"], command="test") as run:
            run.write("a.txt", b"A")
            run.complete()
    (out / PREVIOUS).mkdir()
    (out / PREVIOUS / RECORD).write_text('{"my": "notes"}')
    with pytest.raises(OutputError, match="was not written by prosthand"):
        RunFolder(out, ["a.txt"], command="test").__enter__()
    assert (out / PREVIOUS / RECORD).read_text() == '{"my": "notes"}'


def test_a_dead_writers_temporary_in_the_previous_run_is_removed(tmp_path):
    out = tmp_path / "out"
    with RunFolder(out, ["a.txt"], command="test") as run:
        run.write("a.txt", b"A")
        run.complete()
    _killed(out, ["a.txt"])
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    (out / PREVIOUS / f".{RECORD}.{child.pid}-0123456789ab.tmp").write_bytes(b"{")
    with RunFolder(out, ["a.txt"], command="test") as run:
        run.write("a.txt", b"B")
        run.complete()
    assert not (out / PREVIOUS).exists()


def test_the_summary_never_stays_beside_an_interrupted_record(tmp_path, monkeypatch):
    out = tmp_path / "out"
    real = RunFolder._finish

    def interrupted(self, status, reason):
        if status == "complete":
            raise KeyboardInterrupt  # Ctrl-C between the summary and the record
        real(self, status, reason)

    monkeypatch.setattr(RunFolder, "_finish", interrupted)
    with pytest.raises(KeyboardInterrupt):
        with RunFolder(out, ["a.txt", "summary.json"], command="test", final="summary.json") as run:
            run.write("a.txt", b"A")
            run.complete(b"{}")
    assert not (out / "summary.json").exists() and read_record(out)["status"] == "interrupted"


def test_the_previous_runs_folder_is_not_an_output_folder(previous, capsys):
    out, before = previous
    assert _simulate(["--out", str(out)], capsys)[0] == 0
    code, _, err = _simulate(["--out", str(out / PREVIOUS)], capsys)
    assert code == 2 and "where prosthand keeps a previous run" in err


def test_numpy_gains_from_the_api_are_written_as_numbers(hand, tmp_path):
    from prosthand.config import GainsConfig, SimulateConfig
    from prosthand.outputs import simulate_to_folder

    config = SimulateConfig(controller="pd", gains=GainsConfig(KD=np.full(hand.nv, 0.01))).with_options(duration=0.3)
    run = simulate_to_folder(hand, config, tmp_path / "out", scene=False)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["config"]["gains"]["KD"] == [0.01] * hand.nv and is_complete(tmp_path / "out")
    assert read_record(tmp_path / "out")["metadata"]["config"]["gains"]["KD"] == [0.01] * hand.nv
    assert run.info["controller"] == "pd"


def test_a_stop_raised_inside_a_callback_is_not_printed_but_other_errors_are():
    """SIGINT's KeyboardInterrupt can land in a callback whose exceptions Python only reports (e.g. importlib's
    module-lock weakref callback during start-up): while main runs, that report is silenced (the stop is
    remembered and raised at the next check_stop), while any other exception in a callback is still reported."""
    import gc
    import weakref

    from prosthand import cli

    class Thing:
        pass

    def raising(exc):
        def callback(_ref):
            raise exc
        return callback

    reported = []
    outer = sys.unraisablehook
    sys.unraisablehook = lambda report: reported.append(type(report.exc_value).__name__)
    try:
        restore = cli._handle_signals()
        try:
            for exc in (KeyboardInterrupt(), cli.Terminated(), ValueError("a real bug")):
                thing = Thing()
                ref = weakref.ref(thing, raising(exc))
                del thing
                gc.collect()
                assert ref() is None
        finally:
            restore()
        assert "quiet_stop" not in repr(sys.unraisablehook)  # restored
    finally:
        sys.unraisablehook = outer
    assert reported == ["ValueError"]
