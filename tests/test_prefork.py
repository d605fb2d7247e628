"""Plot helpers forked before the simulation (prosthand._workers.Standby, outputs.plot_helpers): the same files
as a serial run, matplotlib never imported by the simulating process, a failed helper's work redone, and no
helper left behind by a fault, a Ctrl-C or a parent killed outright."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from prosthand import load_hand
from prosthand._workers import Standby, can_fork
from prosthand.config import SimulateConfig
from prosthand.errors import SimulationError
from prosthand import outputs

SHORT = SimulateConfig().with_options(duration=0.4)
needs_fork = pytest.mark.skipif(not can_fork(), reason="forking helpers is not possible here")


def _children(parent: int) -> set[int]:
    """Live (not zombie) processes whose parent is `parent`, from /proc."""
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            state, ppid = stat.rsplit(")", 1)[1].split()[:2]
            if int(ppid) == parent and state != "Z":
                found.add(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _until(condition, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.02)
    return condition()


@needs_fork
def test_prefork_writes_the_serial_runs_files_without_matplotlib_in_the_parent(tmp_path):
    """A fresh process running simulate_to_folder(workers=2) never imports matplotlib (the helper does) and
    writes the same PNG bytes, under the same names, as a serial run (workers=1) of the same config."""
    script = textwrap.dedent(f"""
        import sys
        from prosthand import load_hand
        from prosthand.config import SimulateConfig
        from prosthand.outputs import simulate_to_folder
        run = simulate_to_folder(load_hand(), SimulateConfig().with_options(duration=0.4), {str(tmp_path / 'fork')!r},
                                 workers=2)
        print("matplotlib" in sys.modules, len(run.files))
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    imported, count = done.stdout.split()
    assert imported == "False"
    serial = outputs.simulate_to_folder(load_hand(), SHORT, tmp_path / "serial", workers=1)
    assert int(count) == len(serial.files)
    pngs = sorted(p.name for p in (tmp_path / "serial").glob("*.png"))
    assert pngs == sorted(p.name for p in (tmp_path / "fork").glob("*.png")) and len(pngs) == 12
    for name in pngs:
        assert (tmp_path / "fork" / name).read_bytes() == (tmp_path / "serial" / name).read_bytes(), name


def _toy(tmp_path: Path):
    """build(payload) for Standby: `payload` jobs, each writing k.<pid> and returning k; reply "done"."""
    def build(n):
        def job(k):
            def write():
                (tmp_path / f"{k}.{os.getpid()}").touch()
                return k
            return write
        return [job(k) for k in range(n)], [1.0] * n, ("done", n)
    return build


def _marker(tmp_path: Path):
    def warm():  # written whole, then renamed: a reader never sees it empty
        (tmp_path / "helper.pid.tmp").write_text(str(os.getpid()))
        os.replace(tmp_path / "helper.pid.tmp", tmp_path / "helper.pid")
    return warm


@needs_fork
def test_a_standby_helper_runs_every_job_across_two_processes(tmp_path):
    with Standby(2, _toy(tmp_path), warm=_marker(tmp_path)) as standby:
        assert standby
        with standby.start(6) as batch:
            assert batch.wait() == ("done", 6)
    runners = {p.name.split(".")[0]: int(p.suffix[1:]) for p in tmp_path.glob("*.*") if p.name != "helper.pid"}
    assert sorted(runners) == [str(k) for k in range(6)]  # each job once
    helper = int((tmp_path / "helper.pid").read_text())
    assert os.getpid() not in runners.values() and helper in runners.values() and len(set(runners.values())) == 2
    assert not _alive(helper)


@needs_fork
def test_a_finished_helper_is_never_signalled_after_it_was_reaped(tmp_path, monkeypatch):
    """Its pid may belong to another process by then: no kill or killpg once the batch has reaped it."""
    with Standby(2, _toy(tmp_path), warm=_marker(tmp_path)) as standby:
        with standby.start(2) as batch:
            signalled = []
            real_kill, real_killpg = os.kill, os.killpg
            monkeypatch.setattr(os, "kill", lambda pid, sig: (signalled.append(pid), real_kill(pid, sig)))
            monkeypatch.setattr(os, "killpg", lambda pid, sig: (signalled.append(pid), real_killpg(pid, sig)))
            assert batch.wait() == ("done", 2)
    assert signalled == []


@needs_fork
def test_ctrl_c_while_the_helper_is_forked_leaves_no_helper(tmp_path, monkeypatch):
    """A SIGINT that arrives while the fork holds it blocked is handled as the parent unblocks it: the helper,
    whose pid the caller never gets, is killed there."""
    real_fork = os.fork

    def fork_then_interrupt():
        pid = real_fork()
        if pid:
            os.kill(os.getpid(), signal.SIGINT)  # pending until the parent unblocks SIGINT
        return pid

    monkeypatch.setattr(os, "fork", fork_then_interrupt)

    def warm():
        (tmp_path / "helper.pid").write_text(str(os.getpid()))
        time.sleep(30)

    with pytest.raises(KeyboardInterrupt):
        Standby(2, _toy(tmp_path), warm=warm)
    assert not any(_alive(pid) for pid in _children(os.getpid()))  # killed and reaped


@needs_fork
@pytest.mark.parametrize("how", ["killed", "raises"])
def test_a_helper_that_dies_has_its_work_redone_here(tmp_path, how):
    build = _toy(tmp_path)

    def failing(n):
        if os.getpid() != parent:
            raise RuntimeError("fails in the helper only")
        return build(n)

    parent = os.getpid()
    with Standby(2, build if how == "killed" else failing, warm=_marker(tmp_path)) as standby:
        assert _until(lambda: (tmp_path / "helper.pid").exists(), 30)
        helper = int((tmp_path / "helper.pid").read_text())
        if how == "killed":
            os.kill(helper, signal.SIGKILL)
        assert standby.start(4).wait() == ("done", 4)
    assert sorted(p.name for p in tmp_path.glob(f"*.{parent}")) == [f"{k}.{parent}" for k in range(4)]
    assert not _alive(helper)


@needs_fork
def test_a_failed_simulation_leaves_no_helper_and_writes_its_partial_results(tmp_path, monkeypatch):
    hand = load_hand()
    seen: list[set[int]] = []
    real = outputs.assemble

    class Failing:
        def __init__(self, experiment):
            self.experiment = experiment

        def run(self, progress=None):
            seen.append(_children(os.getpid()))  # the helper, forked before the simulation
            partial = self.experiment.run(progress).result
            raise SimulationError("blew up (test)", time=0.2, joint="little_dip", partial=partial)

    monkeypatch.setattr(outputs, "assemble", lambda h, c: Failing(real(h, c)))
    before = _children(os.getpid())
    with pytest.raises(SimulationError, match="results_partial"):
        outputs.simulate_to_folder(hand, SHORT, tmp_path / "out", workers=2)
    assert len(seen[0] - before) == 1
    assert _children(os.getpid()) == before
    assert (tmp_path / "out" / "results_partial.npz").is_file()
    assert not list((tmp_path / "out").glob("*.png"))


@needs_fork
def test_a_parent_killed_outright_leaves_no_waiting_helper(tmp_path):
    script = textwrap.dedent(f"""
        import os, time
        from pathlib import Path
        from prosthand._workers import Standby
        def warm():  # written whole, then renamed: never read empty
            Path({str(tmp_path / 'helper.tmp')!r}).write_text(str(os.getpid()))
            os.replace({str(tmp_path / 'helper.tmp')!r}, {str(tmp_path / 'helper.pid')!r})
        standby = Standby(2, lambda payload: ([], [], None), warm=warm)
        time.sleep(600)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script])
    try:
        assert _until(lambda: (tmp_path / "helper.pid").exists(), 60)
        helper = int((tmp_path / "helper.pid").read_text())
        assert _alive(helper)
    finally:
        parent.kill()
        parent.wait()
    assert _until(lambda: not _alive(helper), 10)  # end of file on its socket: it leaves


@needs_fork
def test_ctrl_c_during_the_simulation_exits_130_with_no_helper_left(tmp_path):
    command = [sys.executable, "-m", "prosthand", "simulate", "--out", str(tmp_path / "out"), "--quiet",
               "--duration", "200"]
    run = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        def forked():  # the plot helper, forked before the simulation (same command line; not e.g. git)
            mine = Path(f"/proc/{run.pid}/cmdline").read_bytes()
            return {pid for pid in _children(run.pid) if Path(f"/proc/{pid}/cmdline").read_bytes() == mine}

        assert _until(lambda: bool(forked()), 60)
        helpers = forked()
        time.sleep(0.3)
        run.send_signal(signal.SIGINT)
        _, err = run.communicate(timeout=60)
    finally:
        run.kill()
        run.wait()
    assert run.returncode == 130, err
    assert "interrupted" in err
    assert _until(lambda: not any(_alive(pid) for pid in helpers), 5)


@needs_fork
def test_ctrl_c_whose_interrupt_leaves_code_run_from_a_string_still_exits_130(tmp_path):
    """The start-up after the fork creates dataclasses and namedtuples (lazy imports), whose methods exec() runs
    from a string: a Ctrl-C landing there must still end as 130 with one line and no helper left. (CPython marks
    a process whose plain KeyboardInterrupt left such code as stopped by an unhandled Ctrl-C, even when it is
    handled later, and `python -m` then exits by SIGINT: status -2, the rare failure of the test above.)

    The Ctrl-C is raised, by the real signal machinery, inside code exec() runs from a string, just after the
    helper was forked (sitecustomize, imported by the interpreter before prosthand runs, wraps the hand's loading).
    """
    site, seen = tmp_path / "site", tmp_path / "children"
    site.mkdir()
    (site / "sitecustomize.py").write_text(textwrap.dedent(f"""
        import os
        from pathlib import Path
        import prosthand.cli.simulate as simulate

        load_hand = simulate.load_hand

        def interrupted(*args, **kwargs):  # the plot helper is forked by now
            stats = []
            for p in Path("/proc").glob("[0-9]*/stat"):
                try:
                    stats.append(p.read_text())
                except OSError:  # a process that ended meanwhile
                    pass
            mine = [s.split()[0] for s in stats if s.rsplit(")", 1)[1].split()[1] == str(os.getpid())]
            Path({str(seen)!r}).write_text(" ".join(mine))
            exec("import signal; signal.raise_signal(signal.SIGINT)")  # the interrupt leaves exec'd code
            return load_hand(*args, **kwargs)

        simulate.load_hand = interrupted
    """))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")]))}
    run = subprocess.run([sys.executable, "-m", "prosthand", "simulate", "--out", str(tmp_path / "out"), "--quiet",
                          "--duration", "0.2"], env=env, capture_output=True, text=True, timeout=120)
    helpers = {int(pid) for pid in seen.read_text().split()}  # the Ctrl-C was raised, after the fork
    assert helpers
    assert run.returncode == 130, run.stderr
    assert run.stderr == "prosthand simulate: interrupted\n"
    assert _until(lambda: not any(_alive(pid) for pid in helpers), 5)
