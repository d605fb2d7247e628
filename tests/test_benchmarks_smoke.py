"""The benchmark scripts run (smoke runs, ``--quick``) and print the documented JSON; the hand-written
closed-loop baseline they time computes the same dynamics as Pinocchio. No timing is asserted."""

from __future__ import annotations

import importlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def _run(script: str) -> dict:
    done = subprocess.run([sys.executable, str(BENCHMARKS / script), "--quick", "--json"], capture_output=True,
                          text=True, timeout=120, cwd=BENCHMARKS.parent)
    assert done.returncode == 0, done.stderr
    assert "| " in done.stderr  # the table goes to stderr when the JSON is on stdout
    return json.loads(done.stdout)


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


MACHINE_KEYS = {"cpu", "cores", "os", "python", "numpy", "pin"}


def test_bench_dynamics_json_has_every_quantity_scope_and_backend(hand):
    doc = _run("bench_dynamics.py")
    assert set(doc) == {"machine", "results"}
    assert MACHINE_KEYS <= set(doc["machine"])
    rows = doc["results"]
    assert all(set(r) == {"quantity", "scope", "backend", "batch", "us_per_state_median", "us_iqr"} for r in rows)
    assert all(_positive(r["us_per_state_median"]) and r["us_iqr"] >= 0 for r in rows)
    scopes = set(hand.digits) | {"hand"}
    for quantity in ("M", "C", "c", "G", "ID", "FD", "Y_SL"):
        for scope in scopes:
            have = {(r["backend"], r["batch"]) for r in rows if r["quantity"] == quantity and r["scope"] == scope}
            expected = {("closed-form", 1), ("pinocchio", 1), ("pinocchio-loop", 1), ("closed-form", 10),
                        ("pinocchio-loop", 10)}
            if quantity in ("ID", "FD"):  # Pinocchio's parallel functions exist for RNEA and ABA only
                expected |= {("pinocchio-parallel-1t", 10), ("pinocchio-parallel-2t", 10)}
            assert have == expected, (quantity, scope)


def test_bench_closed_loop_json_has_every_run_and_the_targets():
    doc = _run("bench_closed_loop.py")
    assert {"machine", "runs", "controller_step", "targets", "settings"} == set(doc)
    assert MACHINE_KEYS <= set(doc["machine"])
    runs = {r["name"]: r for r in doc["runs"]}
    assert all(set(r) == {"name", "wall_s", "steps", "real_time_factor", "max_dev_from_reference_deg"}
               for r in doc["runs"])
    assert {"adaptive/standard", "adaptive/base", "computed-torque", "pd"} < set(runs) and len(runs) == 5
    for r in runs.values():
        assert _positive(r["wall_s"]) and r["steps"] > 0 and _positive(r["real_time_factor"])
        assert 0 <= r["max_dev_from_reference_deg"] < 1.0  # a short run stays near its reference
    assert [s["params"] for s in doc["controller_step"]] == ["standard", "base"]
    assert all(_positive(s["us_median"]) for s in doc["controller_step"])
    assert all(isinstance(t["pass"], bool) and math.isfinite(t["value"]) for t in doc["targets"])
    assert doc["settings"]["baseline_check"] < 1e-10


@pytest.fixture(scope="module")
def closed_loop_module():
    sys.path.insert(0, str(BENCHMARKS))
    try:
        module = importlib.import_module("bench_closed_loop")
    finally:
        sys.path.remove(str(BENCHMARKS))
    return module


def test_hand_written_baseline_is_pinocchio_dynamics(hand, rng, closed_loop_module):
    """The baseline's plant and regressor against Pinocchio (aba; M ar + C vr + g) at random states."""
    for _ in range(5):
        assert closed_loop_module.check_baseline(hand, rng) < 1e-11


def test_hand_written_loop_matches_the_adaptive_law(hand, rng, closed_loop_module):
    """The baseline's right-hand side equals prosthand's adaptive law (base parameters) on the Pinocchio plant."""
    from prosthand.config import SimulateConfig
    from prosthand.experiment import build_controller

    law = build_controller(hand, SimulateConfig(params="base"))
    qd, qd_dot, qd_ddot = (rng.standard_normal(hand.nv) for _ in range(3))
    loop = closed_loop_module.LoopByHand(hand, law.gains, lambda t: (qd, qd_dot, qd_ddot))
    q, v = hand.random_configuration(rng), rng.standard_normal(hand.nv)
    pi_hat = law.dynamics.parameters() * rng.uniform(0.5, 2.0, law.dynamics.n_parameters)
    dx = loop(0.0, np.concatenate([q, v, pi_hat]))
    tau, pi_dot = law.output(0.0, q, v, qd, qd_dot, qd_ddot, pi_hat)
    np.testing.assert_allclose(dx[:hand.nv], v, rtol=0, atol=0)
    np.testing.assert_allclose(dx[hand.nv:2 * hand.nv], hand.forward_dynamics(q, v, tau), rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(dx[2 * hand.nv:], pi_dot, rtol=1e-10, atol=1e-18)


@pytest.mark.parametrize("script, rows, keys", [
    ("bench_adaptation.py", "results", {"law", "us_per_step_median", "ratio_to_gradient"}),
    ("bench_any_urdf.py", "results", {"plan", "params", "n_parameters", "worst_err_after_1s_deg", "steps"}),
    ("bench_grasp.py", "runs", {"name", "wall_s", "steps", "real_time_factor", "held"}),
    ("bench_run_files.py", "variants", {"name", "total_s", "startup_s", "simulation_s", "files_s", "cpu_s"}),
])
def test_the_newer_benchmarks_print_their_json(script, rows, keys):
    """The controller-step, any-URDF, grasp and end-to-end files benchmarks (bench_plots and bench_sweep take
    longer: their parts are tested by the plots' and the sweep's own tests)."""
    document = _run(script)
    assert MACHINE_KEYS <= set(document["machine"]) and document[rows]
    for row in document[rows]:
        assert keys <= set(row), row
        numbers = [row[k] for k in keys if isinstance(row[k], (int, float)) and not isinstance(row[k], bool)]
        assert all(_positive(x) for x in numbers), row
