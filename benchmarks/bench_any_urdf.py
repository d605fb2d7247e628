"""Any URDF: example-robot-data's Allegro hand tracking a fingertip plan and the joint-space cubic.

Usage::

    python benchmarks/bench_any_urdf.py [--json] [--quick]

Each row is one run of ``prosthand.experiment.run`` (the adaptive law; ``--lenient-inertia``'s
reading of the Allegro URDF): the plan (the default fingertip plan, inside the joint limits, or the
joint-space cubic), the parameters (94 numerical base parameters or the 160 standard ones), the
worst tracking error after 1 s (deg, with its joint), the integrator's steps, the wall time of the
simulation and of assembling the run (the plan: numerical IK at 501 knots for the fingertip plan; the
law: the numerical base parameters' QR), and the plan's joint-limit excursions. 20 s runs (``--quick``: 2 s, a smoke run, not a measurement). ``--json`` prints
``{"machine", "results": [{"plan", "params", "n_parameters", "worst_err_after_1s_deg", "worst_joint",
"steps", "simulation_s", "assemble_s", "limit_excursions"}]}`` on stdout (the table on stderr).
"""

from __future__ import annotations

import argparse
import time
import warnings

from _common import emit, machine, machine_text, table
from prosthand import URDFWarning, load_hand
from prosthand.config import SimulateConfig, from_dict
from prosthand.experiment import assemble

RUNS = (("fingertip", "base"), ("fingertip", "standard"), ("joint-cubic", "base"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)  # four fingertip links break the triangle inequality
        hand = load_hand("erd:allegro_right_hand", lenient_inertia=True)
    duration = 2.0 if args.quick else 20.0
    rows, results = [], []
    for kind, params in RUNS:
        config = from_dict({"params": params, "plan": {"kind": kind}}).with_options(duration=duration)
        started = time.perf_counter()
        experiment = assemble(hand, config)
        assemble_s = time.perf_counter() - started
        started = time.perf_counter()
        result = experiment.run().result
        simulation_s = time.perf_counter() - started
        worst = max(result.metrics(), key=lambda m: m.max_abs_err_after_deg)
        excursions = [str(v) for v in experiment.plan.limit_report(hand)]
        steps = result.metadata["steps"]
        count = experiment.controller.dynamics.n_parameters
        results.append({"plan": kind, "params": params, "n_parameters": count,
                        "worst_err_after_1s_deg": worst.max_abs_err_after_deg, "worst_joint": worst.name,
                        "steps": steps, "simulation_s": simulation_s, "assemble_s": assemble_s,
                        "limit_excursions": excursions})
        rows.append([kind, f"{params} ({count})", f"{worst.max_abs_err_after_deg:.3f} ({worst.name})", str(steps),
                     f"{simulation_s:.2f}", f"{assemble_s:.2f}", str(len(excursions))])
    text = "\n".join([machine_text(machine()), f"Allegro hand, adaptive law, {duration:g} s", "",
                      table(["plan", "parameters", "worst error after 1 s, deg", "steps", "simulation s", "assemble s",
                             "limit excursions"], rows)])
    emit({"machine": machine(), "results": results}, text, args.json)


if __name__ == "__main__":
    main()
