"""Grasp with contact: speed of the default grasp, plant equivalence, and the mass x friction table.

Rows:

- ``grasp``: the default scenario of ``prosthand grasp`` (``GraspConfig()``: 10 s simulated, the
  rod of 0.05 kg at friction 0.8, MuJoCo's RK4 at 0.5 ms, control at 2 kHz): wall and CPU time of
  ``run_grasp`` (median of ``--repeats``; the CPU time is this process's, which a loaded machine
  inflates less), control periods, real-time factor. Target: <= 10 s wall (real time or better),
  aim 5 times real time. ``grasp, implicitfast``: the same with MuJoCo's implicitfast integrator.
- ``equivalence``: the same controller and the paper's plan (20 s) without contact on the Pinocchio
  free-motion plant and on the MuJoCo plant: the largest joint-angle difference (deg, target
  <= 0.01), and M(q), g(q) of MuJoCo against Pinocchio's over 50 seeded configurations
  (largest relative difference, target <= 1e-12).
- ``--table``: the grasp for every object mass x friction of the README's table (held or dropped,
  drop time, slip, peak normal force, the largest friction ratio, the peak torque after the approach).

Usage::

    python benchmarks/bench_grasp.py [--json] [--quick] [--table] [--repeats N]

``--json`` prints ``{"machine", "runs": [{"name", "wall_s", "steps", "real_time_factor", ...}],
"equivalence": {...}, "table": [...], "targets": [...]}`` on stdout (the tables go to stderr);
``--quick`` is a smoke run (1 s simulated, 0.5 s equivalence horizon).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
import pinocchio as pin

from _common import emit, machine, machine_text, table, verdict
from prosthand import load_hand
from prosthand.contact import GraspConfig, run_grasp
from prosthand.contact.scenario import build_controller
from prosthand.planning import paper_plan
from prosthand.plants import FreeMotionPlant, MujocoPlant, run_sampled

MASSES = (0.005, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5)
FRICTIONS = (0.3, 0.5, 0.8, 1.0)


def grasp_row(hand, config: GraspConfig, repeats: int) -> dict:
    walls, cpus, result = [], [], None
    for _ in range(repeats):
        started, cpu = time.perf_counter(), time.process_time()
        result = run_grasp(hand, config)
        walls.append(time.perf_counter() - started)
        cpus.append(time.process_time() - cpu)
    wall = float(np.median(walls))
    return {"name": "grasp", "wall_s": wall, "cpu_s": float(np.median(cpus)),
            "steps": result.simulation.metadata["steps"], "real_time_factor": config.duration / wall,
            "held": result.held, "slip_mm": result.slip_mm, "integrator": config.integrator}


def equivalence(hand, duration: float) -> dict:
    config = GraspConfig()
    controller = build_controller(hand, config, {d: np.array([1.0, 0.0, 0.0]) for d in hand.digits})
    plan = paper_plan(hand)
    runs, walls = {}, {}
    for plant in (FreeMotionPlant(hand, timestep=config.timestep), MujocoPlant(hand, timestep=config.timestep)):
        started = time.perf_counter()
        runs[plant.name] = run_sampled(plant, controller, plan, duration=duration, rate=config.rate)
        walls[plant.name] = time.perf_counter() - started
    deviation = float(np.degrees(np.abs(runs["pinocchio"].q - runs["mujoco"].q)).max())
    mujoco = MujocoPlant(hand)
    pin.seed(0)
    worst_m = worst_g = 0.0
    for _ in range(50):
        q = pin.randomConfiguration(hand.model)
        m_ref, g_ref = hand.mass_matrix(q), hand.gravity(q)
        worst_m = max(worst_m, float(np.abs(mujoco.mass_matrix(q) - m_ref).max() / np.abs(m_ref).max()))
        worst_g = max(worst_g, float(np.abs(mujoco.gravity(q) - g_ref).max() / np.abs(g_ref).max()))
    return {"duration_s": duration, "max_joint_deviation_deg": deviation, "M_max_rel_diff": worst_m,
            "g_max_rel_diff": worst_g, "wall_s": walls}


def grasp_table(hand, duration: float | None) -> list[dict]:
    rows = []
    for mass in MASSES:
        for mu in FRICTIONS:
            config = GraspConfig(object_mass=mass, friction=mu)
            if duration is not None:
                config = replace(config, duration=duration, release_time=min(config.release_time, duration / 2))
            try:
                result = run_grasp(hand, config)
                s = result.summary()
                rows.append({"object_mass_kg": mass, "friction": mu, "held": s["held"],
                             "drop_time_s": s["drop_time_s"], "slip_mm": s["slip_mm"],
                             "max_normal_force_N": max(c["max_normal_force_N"] for c in s["contacts"]),
                             "max_friction_ratio": max(c["max_friction_ratio"] for c in s["contacts"]),
                             "peak_torque_after_approach_Nm": max(j["peak_torque_after_approach_Nm"]
                                                                  for j in s["joints"]), "fault": None})
            except Exception as exc:  # a fault is a result of the table too
                rows.append({"object_mass_kg": mass, "friction": mu, "held": False, "fault": str(exc)})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--table", action="store_true")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    hand = load_hand()
    config = GraspConfig(duration=1.0, release_time=0.5) if args.quick else GraspConfig()
    row = grasp_row(hand, config, 1 if args.quick else args.repeats)
    fast = grasp_row(hand, replace(config, integrator="implicitfast"), 1 if args.quick else args.repeats)
    fast["name"] = "grasp, implicitfast"
    eq = equivalence(hand, 0.5 if args.quick else 20.0)
    rows = grasp_table(hand, 1.0 if args.quick else None) if args.table else []
    targets = [{"target": "default grasp <= 10 s wall (real time or better)", "ok": row["wall_s"] <= 10.0},
               {"target": "aim: 5 times real time", "ok": row["real_time_factor"] >= 5.0},
               {"target": "no-contact trajectories within 0.01 deg of Pinocchio's", "ok":
                eq["max_joint_deviation_deg"] <= 0.01},
               {"target": "M and g within 1e-12 relative", "ok": max(eq["M_max_rel_diff"], eq["g_max_rel_diff"]) <= 1e-12}]
    text = [machine_text(machine()), "",
            table(["run", "simulated s", "wall s", "CPU s", "control periods", "x real time", "held", "slip mm"],
                  [[r["name"], f"{config.duration:g}", f"{r['wall_s']:.2f}", f"{r['cpu_s']:.2f}", str(r["steps"]),
                    f"{r['real_time_factor']:.2f}", str(r["held"]), f"{r['slip_mm']:.3f}"] for r in (row, fast)]), "",
            table(["equivalence", "horizon s", "max dev deg", "M rel", "g rel"],
                  [["pinocchio vs mujoco", f"{eq['duration_s']:g}", f"{eq['max_joint_deviation_deg']:.2e}",
                    f"{eq['M_max_rel_diff']:.1e}", f"{eq['g_max_rel_diff']:.1e}"]])]
    if rows:
        text += ["", table(["mass kg", "mu", "held", "drop s", "slip mm", "max fn N", "max ratio", "peak tau N m"],
                           [[f"{r['object_mass_kg']:g}", f"{r['friction']:g}", "yes" if r["held"] else "no",
                             "-" if r.get("drop_time_s") is None else f"{r['drop_time_s']:.2f}",
                             f"{r.get('slip_mm', float('nan')):.2f}", f"{r.get('max_normal_force_N', float('nan')):.2f}",
                             f"{r.get('max_friction_ratio', float('nan')):.2f}",
                             f"{r.get('peak_torque_after_approach_Nm', float('nan')):.3f}"] for r in rows])]
    text += ["", table(["target", "verdict"], [[t["target"], verdict(t["ok"])] for t in targets])]
    emit({"machine": machine(), "runs": [row, fast], "equivalence": eq, "table": rows, "targets": targets},
         "\n".join(text), args.json)


if __name__ == "__main__":
    main()
