#!/usr/bin/env python3
"""Reproduce the paper's result and its comparisons: the table in the README.

Runs the paper's 20 s scenario (Table 1 plan, q(0) = 0, pi_hat(0) = 0) on the
embedded hand with the adaptive law on both parameterisations, with the plant's
masses and inertias scaled by 0.5, 1 and 2 (unchanged gains), and the two
baselines: computed torque (eq. 31) on the nominal model, the URDF as given (and,
with the little finger three times heavier, also on the true plant's model), and
PD (the adaptive law's feedback without its model). Also the slower adaptation of docs/model.md, Gains
(Gamma^-1 = 1e-3), which fails the claim with doubled masses.

Usage::

    python benchmarks/reproduce_paper.py           # markdown table
    python benchmarks/reproduce_paper.py --json    # the same as JSON
"""

from __future__ import annotations

import argparse
import json

import prosthand
from prosthand.config import GainsConfig, SimulateConfig
from prosthand.experiment import run

CASES = [
    ("adaptive, standard (140)", SimulateConfig(), 1.0),
    ("adaptive, standard (140)", SimulateConfig(), 0.5),
    ("adaptive, standard (140)", SimulateConfig(), 2.0),
    ("adaptive, base (28)", SimulateConfig(params="base"), 1.0),
    ("adaptive, base (28)", SimulateConfig(params="base"), 0.5),
    ("adaptive, base (28)", SimulateConfig(params="base"), 2.0),
    ("adaptive, base, Gamma^-1 = 1e-3", SimulateConfig(params="base", gains=GainsConfig(Gamma_inv=1e-3)), 1.0),
    ("adaptive, base, Gamma^-1 = 1e-3", SimulateConfig(params="base", gains=GainsConfig(Gamma_inv=1e-3)), 2.0),
    ("computed torque (nominal model)", SimulateConfig(controller="computed-torque"), 1.0),
    ("computed torque (nominal model)", SimulateConfig(controller="computed-torque"), {"little": 3.0}),
    ("computed torque (true model)", SimulateConfig(controller="computed-torque", model="true"), {"little": 3.0}),
    ("adaptive, standard (140)", SimulateConfig(), {"little": 3.0}),
    ("PD (no model)", SimulateConfig(controller="pd"), 1.0),
]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    hand = prosthand.load_hand()
    rows = []
    for name, config, scale in CASES:
        result = run(hand, config.with_options(mass_scale=scale)).result
        metrics = result.metrics()
        worst = max(metrics, key=lambda m: m.max_abs_err_after_deg)
        settle = [m.settle_time_s for m in metrics]
        rows.append({"controller": name, "mass_scale": scale,
                     "worst_err_after_1s_deg": worst.max_abs_err_after_deg, "worst_joint": worst.name,
                     "worst_settle_s": None if None in settle else max(settle),
                     "peak_torque_Nm": max(m.peak_torque_Nm for m in metrics),
                     "all_below_1deg_after_1s": worst.max_abs_err_after_deg < 1.0,
                     "wall_s": result.metadata["wall_time_s"], "steps": result.metadata["steps"]})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print("| controller | masses | worst max abs e after 1 s | all < 1 deg | worst settle (< 1 deg) | peak torque | wall | steps |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        settle = "never" if r["worst_settle_s"] is None else f"{r['worst_settle_s']:.2f} s"
        print(f"| {r['controller']} | {_masses(r['mass_scale'])} | {r['worst_err_after_1s_deg']:.3f} deg ({r['worst_joint']}) "
              f"| {'yes' if r['all_below_1deg_after_1s'] else 'no'} | {settle} | {r['peak_torque_Nm']:.3f} N m "
              f"| {r['wall_s']:.2f} s | {r['steps']} |")
    return 0


def _masses(scale) -> str:
    """x2, or "little x3" for a per-digit scale."""
    if isinstance(scale, dict):
        return ", ".join(f"{name} x{value:g}" for name, value in scale.items())
    return f"x{scale:g}"


if __name__ == "__main__":
    raise SystemExit(main())
