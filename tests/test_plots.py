"""prosthand.plots as a library: no global matplotlib state, Figures returned, the caller's Axes, the suffix sets the
format, limits and their excursions drawn, honest estimates, overlays of runs (API and ``prosthand compare``), the
output folder's files (also rendered by a forked helper)."""

from __future__ import annotations

import io
import json
import math
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.text import Text

from prosthand.cli import main
from prosthand.config import SimulateConfig
from prosthand.errors import InputError, OutputError
from prosthand.experiment import identifiable_estimates, run
from prosthand.outputs import simulation_outputs
from prosthand.plots import (JointLimits, compare, envelope, limit_excursions, plot_all, plot_angles, plot_errors,
                             plot_estimates, plot_torques, start_plot_all)
from prosthand._workers import can_fork, run_jobs
from prosthand.simulation import SimulationResult

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def runs(hand, tmp_path_factory) -> dict[str, tuple[SimulationResult, Path]]:
    """Two short runs of the paper's scenario (0.4 s), PD and adaptive, each saved in its own output folder."""
    out = {}
    for controller in ("pd", "adaptive"):
        result = run(hand, SimulateConfig().with_options(controller=controller, duration=0.4)).result
        folder = tmp_path_factory.mktemp(f"run_{controller}")
        result.save(folder / "results.npz")
        out[controller] = (result, folder)
    return out


@pytest.fixture(scope="module")
def adaptive(runs) -> SimulationResult:
    return runs["adaptive"][0]


def _texts(figure: Figure) -> list[Text]:
    figure.savefig(io.BytesIO(), format="png")  # tick labels exist once drawn
    return [t for t in figure.findobj(Text) if t.get_visible() and t.get_text().strip()]


def test_import_and_plotting_leave_matplotlib_state_alone(runs, tmp_path):
    """In a fresh interpreter on the SVG backend: import, plot, save; the backend, rcParams and pyplot untouched."""
    script = f"""
import json, sys
import matplotlib
matplotlib.use("svg")
before = dict(matplotlib.rcParams)
import prosthand.plots
from prosthand.simulation import SimulationResult
result = SimulationResult.load({str(runs["pd"][1] / "results.npz")!r})
fig = result.plot("errors", digit="little", path={str(tmp_path / "e.png")!r})
print(json.dumps({{"backend": matplotlib.get_backend(), "pyplot": "matplotlib.pyplot" in sys.modules,
                  "rc_same": dict(matplotlib.rcParams) == before, "figure": type(fig).__name__}}))
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "MPLBACKEND": "svg"})
    assert done.returncode == 0, done.stderr
    state = json.loads(done.stdout)
    assert state == {"backend": "svg", "pyplot": False, "rc_same": True, "figure": "Figure"}
    assert (tmp_path / "e.png").read_bytes().startswith(PNG_SIGNATURE)


@pytest.mark.parametrize("suffix", [".pdf", ".svg", ".png"])
def test_the_suffix_sets_the_format(adaptive, tmp_path, suffix):
    path = tmp_path / f"errors{suffix}"
    fig = plot_errors(adaptive, "index", path)
    assert isinstance(fig, Figure)
    data = path.read_bytes()
    if suffix == ".pdf":
        assert data.startswith(b"%PDF")
    elif suffix == ".svg":
        assert ET.fromstring(data).tag.endswith("svg")
    else:
        assert data.startswith(PNG_SIGNATURE)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary left


@pytest.mark.parametrize("name", ["errors.jpg", "errors"])
def test_an_unknown_suffix_is_refused_before_drawing(adaptive, tmp_path, name):
    with pytest.raises(InputError, match=r"path: .*errors.*expected \.png, \.pdf, \.svg"):
        plot_torques(adaptive, path=tmp_path / name)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("options, match", [({"figsize": (0, 2)}, "figsize: expected a number in"),
                                            ({"figsize": "big"}, "figsize: expected"),
                                            ({"dpi": 1e5}, r"dpi: expected a number in \[10, 1200\]"),
                                            ({"time_scale": "symlog"}, "time_scale: expected one of"),
                                            ({"error_scale": "log"}, "error_scale: expected one of"),
                                            ({"figsize": (50, 50), "dpi": 1000}, "pixels")])
def test_bad_options_are_one_line_errors_and_write_nothing(adaptive, tmp_path, options, match):
    with pytest.raises(InputError, match=match):
        plot_errors(adaptive, "thumb", tmp_path / "e.png", **options)
    assert not list(tmp_path.iterdir())
    with pytest.raises(InputError, match="limits.upper: expected 2 values"):
        JointLimits(("a", "b"), np.zeros(2), np.ones(3), np.ones(2), np.ones(2, bool))


def test_plots_draw_into_the_callers_axes(adaptive):
    user = Figure()
    first, whole = user.subplots(1, 2)
    assert plot_errors(adaptive, "little", ax=[first, whole], time_scale="split") is user
    little = adaptive.digits["little"]
    assert len(first.lines) >= len(little) and len(whole.lines) >= len(little)
    first_second = adaptive.t <= adaptive.t[0] + 1.0
    np.testing.assert_allclose(first.lines[0].get_ydata(), np.degrees(adaptive.error[first_second, little[0]]))
    single = Figure().subplots()
    assert adaptive.plot("angles", digit="thumb", ax=single) is single.figure
    np.testing.assert_allclose(single.lines[0].get_ydata(), np.degrees(adaptive.q[:, adaptive.digits["thumb"][0]]))
    with pytest.raises(InputError, match="ax: this plot draws 2 panel"):
        plot_errors(adaptive, "little", ax=first, time_scale="split")
    with pytest.raises(InputError, match="kind"):
        adaptive.plot("bode")
    with pytest.raises(InputError, match="digit: .*pinky"):
        adaptive.plot("errors", digit="pinky")


def test_the_default_error_plot_carries_the_transient_and_the_bound_in_one_panel(adaptive):
    """One panel per digit: time logarithmic beyond 10 ms, the error linear within +-1 deg and logarithmic beyond,
    every sample inside the limits; "split" keeps its linear first second beside the zoomed whole run."""
    from prosthand.simulation import ERROR_BOUND_DEG

    fig = plot_errors(adaptive)
    assert len(fig.axes) == len(adaptive.digits)
    err = np.degrees(adaptive.error)
    for a, joints in zip(fig.axes, adaptive.digits.values()):
        assert a.get_xscale() == "symlog" and a.get_yscale() == "symlog"
        position = a.yaxis.get_transform().transform  # the scale alone: its shape, whatever the limits
        p_half, p_bound, p_10, p_100 = position(np.array([0.5, 1.0, 10.0, 100.0]) * ERROR_BOUND_DEG)
        assert position(np.zeros(1))[0] == pytest.approx(0.0)
        assert p_bound == pytest.approx(2 * p_half)  # linear within the bound
        assert p_100 - p_10 == pytest.approx(p_10 - p_bound)  # a decade is a decade beyond it
        low, high = a.get_ylim()
        assert low <= err[:, joints].min() and err[:, joints].max() <= high
        assert sorted(line.get_ydata()[0] for line in a.lines[len(joints):]) == [-ERROR_BOUND_DEG, ERROR_BOUND_DEG]
    first, whole = plot_errors(adaptive, "little", time_scale="split").axes
    assert first.get_yscale() == whole.get_yscale() == "linear"
    assert plot_errors(adaptive, "little", time_scale="split", error_scale="symlog").axes[0].get_yscale() == "symlog"


def test_desired_drawn_under_the_actual_angle_and_limits_drawn(adaptive, hand):
    ax = Figure().subplots()
    plot_angles(adaptive, "little", ax=ax, hand=hand)
    joint = adaptive.digits["little"][0]
    actual = next(l for l in ax.lines if np.array_equal(l.get_ydata(), np.degrees(adaptive.q[:, joint])))
    desired = next(l for l in ax.lines if np.array_equal(l.get_ydata(), np.degrees(adaptive.q_desired[:, joint])))
    assert desired.get_linewidth() > actual.get_linewidth() and desired.get_zorder() < actual.get_zorder()
    assert desired.get_color() == actual.get_color()
    levels = {round(float(l.get_ydata()[0]), 6) for l in ax.lines if l.get_gid() == "limit"}
    expected = {round(math.degrees(hand.lower[i]), 6) for i in adaptive.digits["little"]}
    expected |= {round(math.degrees(hand.upper[i]), 6) for i in adaptive.digits["little"]}
    assert levels == expected


def test_excursions_are_found_and_written_on_the_plots(adaptive, hand):
    found = limit_excursions(adaptive, hand)
    for i, name in enumerate(adaptive.joint_names):  # what the run shows, computed here from its arrays
        below = hand.lower[i] - adaptive.q[:, i].min()
        mine = [e for e in found if e.joint == name and e.bound == "lower"]
        assert len(mine) == (below > 1e-9) and all(e.excess == pytest.approx(below) for e in mine)
        peak = max(np.abs(adaptive.tau[:, i]).max(), adaptive.tau_peak[i])
        over = [e for e in found if e.joint == name and e.bound == "effort"]
        assert len(over) == (peak - hand.effort[i] > 1e-9) and all(e.excess == pytest.approx(peak - 0.5) for e in over)
    assert any(e.bound == "effort" for e in found)  # the first milliseconds' torque passes 0.5 N m
    # a tighter upper limit than the hand's, given as JointLimits: "exceeds its ... limit by ..."
    i = adaptive.joint_names.index("little_pip")
    upper = np.array(hand.upper, dtype=float)
    upper[i] = adaptive.q[:, i].max() - math.radians(2.5)
    limits = replace(JointLimits.of_hand(hand), upper=upper)
    text = f"pip exceeds its {math.degrees(upper[i]):.3g} deg limit by 2.5 deg"
    assert text in [t.get_text() for t in _texts(plot_angles(adaptive, "little", limits=limits))]
    torque_notes = [t.get_text() for t in _texts(plot_torques(adaptive, hand=hand))]
    assert any(re.fullmatch(r"\w+ exceeds its 0\.5 N m limit by [0-9.]+ N m", n) for n in torque_notes)
    with pytest.raises(InputError, match="hand: has no joint"):
        plot_angles(adaptive, limits=JointLimits(("a",), np.zeros(1), np.ones(1), np.ones(1), np.ones(1, bool)))


def test_estimates_plot_draws_zero_valued_parameters_as_they_are(adaptive, hand):
    names, history, true = identifiable_estimates(adaptive, hand)
    fig = plot_estimates(adaptive, (names, history, true))
    zero = np.abs(true) <= 1e-12 * np.abs(true).max()
    assert zero.any() and (~zero).any()
    *ratio_axes, zero_ax = fig.axes
    assert "true = 0" in zero_ax.get_ylabel()
    drawn = [l for a in ratio_axes for l in a.lines if l.get_linestyle() == "-"]
    assert len(drawn) == (~zero).sum()
    ratios = history[:, ~zero] / true[~zero]
    for line in drawn:  # each drawn ratio is one of the true ratios
        assert any(np.allclose(line.get_ydata(), r) for r in ratios.T)
    absolute = [l.get_ydata() for l in zero_ax.lines if l.get_linestyle() == "-"]
    scale = 10.0 ** int(zero_ax.get_ylabel().split("1e")[1].split(" ")[0])
    assert len(absolute) == zero.sum()
    for values in history[:, zero].T:
        assert any(np.allclose(y * scale, values) for y in absolute)
    with pytest.raises(InputError, match="no parameter estimates"):
        plot_estimates(replace(adaptive, state=np.zeros((adaptive.t.size, 0)), state_names=[]))


def test_column_figures_are_readable_at_a_column_width(adaptive, hand):
    for fig in (plot_errors(adaptive, "little"), plot_angles(adaptive, "little", hand=hand),
                plot_torques(adaptive, "little", hand=hand)):
        assert fig.get_size_inches()[0] == pytest.approx(3.5)
        assert min(t.get_fontsize() for t in _texts(fig)) >= 7
    assert plot_errors(adaptive, "little", column=False).get_size_inches()[0] == pytest.approx(7.0)


def test_envelope_keeps_every_bins_extremes():
    rng = np.random.default_rng(7)
    x = np.linspace(0.0, 20.0, 10001)
    y = rng.normal(size=x.size)
    y[[17, 5000, 9999]] = [40.0, -35.0, 25.0]  # spikes a plain subsample would miss
    xs, ys = envelope(x, y, bins=500)
    assert xs.size <= 1002 and np.all(np.diff(xs) > 0) and np.isin(xs, x).all()
    np.testing.assert_array_equal(ys, y[np.searchsorted(x, xs)])
    bins = np.minimum((x / 20.0 * 500).astype(int), 499)
    for b in (0, 125, 250, 499):
        assert ys[np.isin(xs, x[bins == b])].max() == y[bins == b].max()
        assert ys[np.isin(xs, x[bins == b])].min() == y[bins == b].min()
    assert envelope(x, y, decimate=False)[0] is x


def test_compare_overlays_runs_in_the_api_and_on_the_command_line(runs, hand, tmp_path, capsys):
    folders = [runs["pd"][1], runs["adaptive"][1] / "results.npz"]
    fig = compare(folders, digit="little", hand=hand)
    norm = fig.axes[0]
    assert [t.get_text() for t in norm.get_legend().get_texts()] == [folders[0].name, runs["adaptive"][1].name]
    expected = np.degrees(np.linalg.norm(runs["pd"][0].error[:, list(runs["pd"][0].digits["little"])], axis=1))
    np.testing.assert_allclose(norm.lines[0].get_ydata(), expected)
    assert len(fig.axes) == 1 + 2 * len(runs["pd"][0].digits["little"])
    out = tmp_path / "cmp.pdf"
    assert main(["compare", *map(str, folders), "--labels", "PD,adaptive", "--digit", "thumb", "--out", str(out)]) == 0
    assert out.read_bytes().startswith(b"%PDF") and "PD, adaptive" in capsys.readouterr().out


def test_compare_refuses_runs_of_different_joints(runs, tmp_path, capsys):
    pd = runs["pd"][0]
    other = replace(pd, joint_names=[n.replace("little", "pinky") for n in pd.joint_names])
    other.save(tmp_path / "other.npz")
    with pytest.raises(InputError, match="only in 'other': pinky_dip, pinky_mcp, pinky_pip"):
        compare([pd, tmp_path / "other.npz"], labels=["pd", "other"])
    out = tmp_path / "x.png"
    assert main(["compare", str(runs["pd"][1]), str(tmp_path / "other.npz"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "different joints" in err and not out.exists()
    assert main(["compare", str(tmp_path), "--out", str(out)]) == 2
    assert "holds no results.npz" in capsys.readouterr().err


def test_plot_all_writes_the_files_an_output_folder_lists(pendulum, tmp_path):
    """A run of another hand (the double pendulum: one digit named "joint"), its estimates plot included."""
    config = SimulateConfig().with_options(duration=0.4)
    result = run(pendulum, config).result
    files = plot_all(result, tmp_path, identifiable_estimates(result, pendulum), hand=pendulum)
    listed = [n for n in simulation_outputs(pendulum, config) if n.endswith(".png")]
    assert sorted(p.name for p in files) == sorted(listed) and all(p.is_absolute() for p in files)
    assert all(p.read_bytes().startswith(PNG_SIGNATURE) for p in files)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(listed)  # no temporaries left


def test_per_digit_figures_drawn_again_are_byte_for_byte_new_ones(adaptive, hand, tmp_path):
    """plot_all draws each kind's figures of one digit again on one figure (FigureReuse): every file is the
    PNG of a new figure, whatever digit came before (2 or 3 joints, excursions shaded and written or not)."""
    from prosthand.plots._figure import FigureReuse, render_figure

    upper = np.array(hand.upper, dtype=float)
    for name in ("index_pip", "little_dip"):  # two digits with an upper excursion (a shading and a note)
        i = adaptive.joint_names.index(name)
        upper[i] = adaptive.q[:, i].max() - math.radians(2.0)
    limits = replace(JointLimits.of_hand(hand), upper=upper)
    plots = {"errors": lambda d: plot_errors(adaptive, d), "angles": lambda d: plot_angles(adaptive, d, limits=limits)}
    digits = list(adaptive.digits)
    for kind, plot in plots.items():
        new = {d: render_figure(plot(d), "png") for d in digits}
        reuse = FigureReuse()
        figures = set()
        for d in digits + digits[::-1]:  # thumb (2 joints) after little (3 joints) too
            figure = reuse.draw(lambda: plot(d))
            assert render_figure(figure, "png") == new[d], (kind, d)
            reuse.keep(figure)
            figures.add(id(figure))
        assert len(figures) == 1  # one figure drawn again, not a new one each time
    files = plot_all(adaptive, tmp_path, None, limits=limits)  # its jobs draw again too
    for d in digits:
        assert (tmp_path / f"errors_{d}.png").read_bytes() == render_figure(plot_errors(adaptive, d), "png")
        assert (tmp_path / f"angles_{d}.png").read_bytes() == render_figure(
            plot_angles(adaptive, d, limits=limits), "png")
    assert len(files) == 2 * len(digits) + 1


def test_plots_rendered_in_the_background_while_other_files_are_written(pendulum, tmp_path):
    result = run(pendulum, SimulateConfig().with_options(controller="pd", duration=0.2)).result
    with start_plot_all(result, tmp_path, None, hand=pendulum) as plots:
        result.save(tmp_path / "results.npz")  # meanwhile, in this process
        paths = plots.wait()
    assert sorted(p.name for p in paths) == ["angles_joint.png", "errors_joint.png", "torques.png"]
    assert all(p.read_bytes().startswith(PNG_SIGNATURE) for p in paths)
    with pytest.raises(OutputError, match="other does not exist"):  # checked before anything is rendered
        start_plot_all(result, tmp_path / "other", None)
    (tmp_path / "other").mkdir()
    with pytest.raises(RuntimeError, match="stop"):
        with start_plot_all(result, tmp_path / "other", None):
            raise RuntimeError("stop")
    with pytest.raises(ChildProcessError):  # no helper left running (or unreaped) once the block is left
        os.waitpid(-1, os.WNOHANG)


def test_a_job_that_fails_in_a_helper_process_is_run_again_here(tmp_path):
    parent = os.getpid()

    def job(k):
        def write():
            (tmp_path / f"{k}.{os.getpid()}").touch()  # who ran it
            if k == 3 and os.getpid() != parent:
                raise RuntimeError("fails in the helper only")
            return k
        return write

    # four equal jobs on two processes: 0 and 2 here, 1 and 3 in the helper, whose share is redone here
    assert run_jobs([job(k) for k in range(4)], [1.0] * 4, workers=2) == [0, 1, 2, 3]
    runners = {k: {int(p.suffix[1:]) for p in tmp_path.glob(f"{k}.*")} for k in range(4)}
    assert all(parent in pids for pids in runners.values())
    if can_fork():
        assert runners[0] == runners[2] == {parent} and len(runners[1]) == len(runners[3]) == 2

    def broken():
        raise ValueError("always")

    with pytest.raises(ValueError, match="always"):
        run_jobs([broken, broken], [1.0, 1.0], workers=2)


def test_a_busy_caller_takes_a_smaller_share(tmp_path):
    """start_jobs(busy=...): the calling process, busy with other work first, renders fewer of the jobs."""
    from prosthand._workers import start_jobs

    parent = os.getpid()

    def job(k):
        def write():
            (tmp_path / f"{k}.{os.getpid()}").touch()
            return k
        return write

    with start_jobs([job(k) for k in range(6)], [1.0] * 6, 2, here=True, busy=2.0) as batch:
        done = batch.wait()
    here = [k for k in range(6) if (tmp_path / f"{k}.{parent}").exists()]
    assert sorted(p.name.split(".")[0] for p in tmp_path.iterdir()) == [str(k) for k in range(6)]  # each once
    if can_fork():
        assert len(here) == 2 and [done[k] for k in here] == here  # 2 + 2 busy here against 4 in the helper
    else:
        assert here == list(range(6))


def test_pngs_rendered_by_several_threads_leave_matplotlib_settings_as_they_were():
    """render_figure's PNG setting (text hinting) is local to each render, also when threads render at once:
    the setting after 3 threads x 15 PNGs is the one before, and every PNG equals one rendered alone."""
    import threading

    import matplotlib

    from prosthand.plots._figure import render_figure

    def figure() -> Figure:
        fig = Figure(figsize=(1.5, 1.0))
        axes = fig.add_subplot()
        axes.plot([0.0, 1.0], [1.0, 0.0], label="line")
        axes.set_title("t")
        return fig

    before = matplotlib.rcParams["text.hinting"]
    alone = render_figure(figure(), "png")
    seen: list[bytes] = []

    def work() -> None:
        for _ in range(15):
            seen.append(render_figure(figure(), "png"))

    threads = [threading.Thread(target=work) for _ in range(3)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert matplotlib.rcParams["text.hinting"] == before and len(seen) == 45 and set(seen) == {alone}
