"""Shared by the benchmark scripts: the machine's description, the timer, and output helpers.

Timing method (:func:`measure`). A call is first warmed up (at least 10 calls and
20 ms), which also estimates its cost. Then the timer takes samples: each sample
is ``time.perf_counter_ns()`` around k back-to-back calls, divided by k, with k
chosen so that a sample lasts at least 20 us (so the timer's own ~0.1 us and its
resolution are below 0.5 % of a sample). There are at least ``min_samples``
samples and, over all of them, at least ``min_states`` evaluated states (a call on
a batch of N states counts N): at least 1000 calls of every single-state function.
The result is the median of the samples and their interquartile range
(75th - 25th percentile). Medians, because other jobs share the machine's cores.
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

__all__ = ["Timing", "measure", "median_of", "machine", "machine_text", "emit", "verdict", "table"]

SAMPLE_NS = 20_000  # shortest sample, ns
WARMUP_NS = 20_000_000  # shortest warm-up, ns


@dataclass(frozen=True)
class Timing:
    """Seconds per call: median and interquartile range of the samples, and how much was timed."""

    median_s: float
    iqr_s: float
    calls: int
    samples: int


def measure(call: Callable[[], object], *, states_per_call: int = 1, min_states: int = 1000,
            min_samples: int = 100) -> Timing:
    """Time `call()` (see the module docstring for the method)."""
    warm, started = 0, time.perf_counter_ns()
    while warm < 10 or time.perf_counter_ns() - started < WARMUP_NS:
        call()
        warm += 1
    estimate = (time.perf_counter_ns() - started) / warm
    k = max(1, math.ceil(SAMPLE_NS / max(estimate, 1.0)))
    n_samples = max(min_samples, math.ceil(min_states / (k * states_per_call)))
    samples = np.empty(n_samples)
    clock = time.perf_counter_ns
    for i in range(n_samples):
        t0 = clock()
        for _ in range(k):
            call()
        samples[i] = (clock() - t0) / k
    q1, q2, q3 = np.percentile(samples, [25, 50, 75])
    return Timing(q2 * 1e-9, (q3 - q1) * 1e-9, k * n_samples, n_samples)


def gravity_free(model: pin.Model) -> pin.Model:
    """A copy of `model` without gravity (for C q_dot alone, and the Slotine-Li regressor's second call)."""
    out = pin.Model(model)
    out.gravity = pin.Motion.Zero()
    return out


def median_of(runs: int, call: Callable[[], float]) -> tuple[float, list[float]]:
    """Median and list of `runs` values returned by `call()` (e.g. wall times of whole runs)."""
    values = [call() for _ in range(runs)]
    return float(np.median(values)), values


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(name: str) -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _commit() -> str:
    """The checkout's commit (with '+dirty' if it has local changes), or 'unknown'."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True,
                             timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "")


def machine() -> dict[str, object]:
    """What the numbers were measured on: CPU, cores, load, OS and the versions that matter."""
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = []
    return {"cpu": _cpu_model(), "cores": os.cpu_count(), "load_average_1_5_15min": load,
            "os": platform.platform(), "python": platform.python_version(), "numpy": np.__version__,
            "pin": _version("pin"), "scipy": _version("scipy"), "prosthand": _version("prosthand"),
            "commit": _commit()}


def machine_text(info: dict[str, object]) -> str:
    """One line for people."""
    return (f"{info['cpu']}, {info['cores']} cores (load {info['load_average_1_5_15min']}), {info['os']}; "
            f"Python {info['python']}, numpy {info['numpy']}, pin {info['pin']}, scipy {info['scipy']}, "
            f"prosthand {info['prosthand']} ({info['commit']})")


def emit(document: dict, text: str, as_json: bool) -> None:
    """The JSON document on stdout and the table on stderr (``--json``), or the table on stdout."""
    if as_json:
        print(text, file=sys.stderr)
        print(json.dumps(document, indent=1))
    else:
        print(text)


def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown pipe table, padded to line up in a terminal (first column left-aligned, the rest right)."""
    widths = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header))]

    def line(cells):
        return "| " + " | ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w)
                                 for i, (c, w) in enumerate(zip(cells, widths))) + " |"

    rule = "|" + "|".join(":" + "-" * (w + 1) if i == 0 else "-" * (w + 1) + ":" for i, w in enumerate(widths)) + "|"
    return "\n".join([line(header), rule] + [line(r) for r in rows])
