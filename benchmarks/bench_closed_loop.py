"""Closed-loop speed: the paper's 20 s scenario in prosthand, and the solve_ivp loop a user writes by hand.

For each controller and parameterisation (adaptive with Pinocchio's standard
parameters, adaptive with the closed-form base parameters, computed torque, PD),
``prosthand.experiment.run`` simulates the paper's scenario with the default
``SimulateConfig()`` (read at run time, so the tolerance is whatever the package
ships). Reported: wall time of the whole ``run`` call (plan, controller, simulation,
resampling; median of 3), accepted steps, real-time factor (simulated seconds per
wall second) and the largest joint-angle deviation, in degrees over all joints and
the 500 Hz output grid, from a converged reference: the same configuration at
tolerance 1e-6 (``--check-reference`` also runs 3e-7 and prints how far 1e-6 is
from it).

The peer baseline, in the same run: the closed loop a user writes by hand from the
paper, in plain numpy, integrated by ``scipy.integrate.solve_ivp(method="LSODA")``
(no Jacobian given). Per digit, from the URDF's chain numbers
(``prosthand.dynamics.planar_chains``): the adaptive law with the base-parameter
Slotine-Li regressor, and the plant's forward dynamics M^-1 (tau - C v - g) in the
link angles (see :class:`DigitByHand`). It is checked against Pinocchio before it is
timed, and measured against the adaptive/base reference. It gets the simulator's
tabulated reference (``ReferenceTable``) instead of re-solving the inverse
kinematics at every call: that favours the baseline. Its rtol/atol were chosen so
that its deviation is at the targets' level, below 0.01 deg (see ``BASELINE_RTOL``).

Also timed: one full-hand ``AdaptiveController.output`` call (standard and base),
split into the regressor call, for the standard parameters the two bare
``pin.computeJointTorqueRegressor`` calls inside it, and the Python around them.

Targets, reported and not asserted: the adaptive controller step <= 20 us; the
scenario <= 1 s wall with <= 0.01 deg deviation; >= 10 times faster than the
baseline.

Usage::

    python benchmarks/bench_closed_loop.py [--json] [--quick] [--check-reference]

``--json`` prints ``{"machine": {...}, "runs": [{"name", "wall_s", "steps",
"real_time_factor", "max_dev_from_reference_deg"}], "controller_step": [...],
"targets": [...], "settings": {...}}`` on stdout (the tables go to stderr);
``--quick`` is a smoke run (0.1 s simulated, looser reference, one repeat).
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from _common import emit, gravity_free, machine, machine_text, measure, median_of, table, verdict
from prosthand import Hand, load_hand
from prosthand.config import SimulateConfig
from prosthand.control import Gains
from prosthand.dynamics import ClosedFormHand, PlanarChain, planar_chains
from prosthand.experiment import build_controller, run
from prosthand.planning import paper_plan
from prosthand.simulation import ReferenceTable

RUNS = (("adaptive/standard", "adaptive", "standard"), ("adaptive/base", "adaptive", "base"),
        ("computed-torque", "computed-torque", "standard"), ("pd", "pd", "standard"))
BASELINE_NAME = "solve_ivp LSODA, by hand (adaptive/base)"
REFERENCE_TOLERANCE = 1e-6
CHECK_TOLERANCE = 3e-7
# LSODA's tolerances: from a sweep over 20 s (rtol 1e-3 .. 1e-6, atol 1e-4 .. 1e-8; deviations from the
# adaptive/base reference 0.04 .. 8e-5 deg, walls 2 .. 240 s), the fastest setting that stays below the
# 0.01 deg target with some margin (0.0077 deg): the baseline at the accuracy the targets ask for.
BASELINE_RTOL, BASELINE_ATOL = 1e-4, 3e-5
TARGET_STEP_US, TARGET_WALL_S, TARGET_DEV_DEG, TARGET_SPEEDUP = 20.0, 1.0, 0.01, 10.0


# ------------------------------------------------------------------------------------------------
# The hand-written baseline
# ------------------------------------------------------------------------------------------------

class DigitByHand:
    """One digit as a user writes it from the paper's Appendix A, in plain numpy.

    Link-aligned absolute angles psi = B q + psi0 (B = lower-triangular joint signs),
    rates w = B v; per link the true base parameters ZZ_k = Izz_k + m_k l_k^2 +
    (sum_{j>k} m_j) L_k^2 and MX_k = m_k l_k + (sum_{j>k} m_j) L_k. The kinetic energy
    matrix in w is D_kk = ZZ_k, D_ij = L_i MX_j cos(psi_j - psi_i) (i < j); the
    Coriolis torques in w are F (w*w) with F_ij = -L_i MX_j sin(psi_j - psi_i) (i < j),
    F antisymmetric; gravity MX_k (g_x sin psi_k - g_y cos psi_k); then M = B^T D B and
    so on. Needs the centres of mass on the link axes (the paper's hand).
    """

    def __init__(self, chain: PlanarChain, first_column: int) -> None:
        if np.any(np.abs(chain.com_across) > 1e-12):
            raise SystemExit(f"the hand-written baseline needs centres of mass on the link axes; digit "
                             f"'{chain.digit}' has one {chain.com_across.max():.3g} m off")
        n = chain.n
        self.idx = np.array(chain.joint_indices)
        self.cols = np.arange(first_column, first_column + 2 * n)
        self.n = n
        length, beyond = chain.link_lengths, chain.mass_beyond
        self.zz = chain.inertia_zz + chain.masses * chain.com_along**2 + beyond * length**2
        self.mx = chain.masses * chain.com_along + beyond * length
        self.base = np.column_stack([self.zz, self.mx]).reshape(-1)  # (ZZ_1, MX_1, ZZ_2, ...)
        self.B = np.tril(np.ones((n, n))) * chain.joint_signs
        self.psi0 = chain.link_offsets
        self.L_pairs = np.triu(np.ones((n, n)), 1) * length[:, None]  # L_i where i < j
        self.gx, self.gy = chain.gravity

    def _trig(self, q):
        psi = self.B @ q + self.psi0
        rel = psi[None, :] - psi[:, None]  # [i, j] = psi_j - psi_i
        return psi, np.cos(rel), np.sin(rel)

    def acceleration(self, q, v, tau):
        """Plant: M(q)^-1 (tau - C(q, v) v - g(q)), (n,), rad/s^2."""
        psi, cos, sin = self._trig(q)
        w = self.B @ v
        d = self.L_pairs * self.mx[None, :] * cos
        d = d + d.T + np.diag(self.zz)
        f = -self.L_pairs * self.mx[None, :] * sin
        f = f - f.T
        g = self.mx * (self.gx * np.sin(psi) - self.gy * np.cos(psi))
        m = self.B.T @ d @ self.B
        return np.linalg.solve(m, tau - self.B.T @ (f @ (w * w) + g))

    def regressor(self, q, v, vr, ar):
        """Slotine-Li regressor Y (n, 2n) with Y @ base = M ar + C(q, v) vr + g, columns (ZZ_1, MX_1, ...)."""
        psi, cos, sin = self._trig(q)
        alpha, ww = self.B @ ar, (self.B @ v) * (self.B @ vr)
        n, diag = self.n, np.arange(self.n)
        y = np.zeros((n, n, 2))
        y[:, :, 1] = self.L_pairs * (cos * alpha[None, :] - sin * ww[None, :])  # MX_j in rows i < j
        y[diag, diag, 0] = alpha
        y[diag, diag, 1] = ((self.L_pairs * (cos * alpha[:, None] + sin * ww[:, None])).sum(axis=0)
                            + self.gx * np.sin(psi) - self.gy * np.cos(psi))
        return self.B.T @ y.reshape(n, 2 * n)


class LoopByHand:
    """The adaptive closed loop on the plant, x = (q, v, pi_hat), for ``solve_ivp``."""

    def __init__(self, hand: Hand, gains: Gains, reference) -> None:
        self.digits, start = [], 0
        for chain in planar_chains(hand).values():
            self.digits.append(DigitByHand(chain, start))
            start += 2 * chain.n
        self.nv, self.n_parameters = hand.nv, start
        self.lam, self.kd, self.gamma = gains.Lambda, gains.KD, gains.Gamma_inv
        self.reference = reference

    def __call__(self, t, x):
        nv = self.nv
        q, v, pi_hat = x[:nv], x[nv:2 * nv], x[2 * nv:]
        qd, qd_dot, qd_ddot = self.reference(t)
        e, e_dot = qd - q, qd_dot - v
        r, vr, ar = e_dot + self.lam * e, qd_dot + self.lam * e, qd_ddot + self.lam * e_dot
        dx = np.empty_like(x)
        dx[:nv] = v
        for d in self.digits:
            i, cols = d.idx, d.cols
            y = d.regressor(q[i], v[i], vr[i], ar[i])
            tau = y @ pi_hat[cols] + self.kd[i] * r[i]
            dx[nv + i] = d.acceleration(q[i], v[i], tau)
            dx[2 * nv + cols] = self.gamma[cols] * (y.T @ r[i])
        return dx


def check_baseline(hand: Hand, rng: np.random.Generator) -> float:
    """Largest relative difference of the hand-written plant and regressor from Pinocchio at a random state."""
    q, v, vr, ar, tau = (hand.random_configuration(rng),) + tuple(rng.standard_normal(hand.nv) for _ in range(4))
    worst = 0.0
    m, c = hand.mass_matrix(q), hand.coriolis_matrix(q, v)
    accel, g = hand.forward_dynamics(q, v, tau), hand.gravity(q)
    for chain in planar_chains(hand).values():
        d, i = DigitByHand(chain, 0), np.array(chain.joint_indices)
        pairs = ((d.acceleration(q[i], v[i], tau[i]), accel[i]),
                 (d.regressor(q[i], v[i], vr[i], ar[i]) @ d.base, (m @ ar + c @ vr + g)[i]))
        for mine, theirs in pairs:
            worst = max(worst, float(np.abs(mine - theirs).max() / np.abs(theirs).max()))
    return worst


@dataclass(frozen=True)
class Run:
    name: str
    wall_s: float
    walls: list[float]
    steps: int
    duration: float
    deviation_deg: float

    def row(self) -> dict:
        return {"name": self.name, "wall_s": self.wall_s, "steps": self.steps,
                "real_time_factor": self.duration / self.wall_s, "max_dev_from_reference_deg": self.deviation_deg}


def run_baseline(hand: Hand, config: SimulateConfig, rtol: float, atol: float):
    """Plan, reference table and solve_ivp from scratch: (wall s, steps, t grid, q on it, solution)."""
    started = time.perf_counter()
    plan = paper_plan(hand)
    options = config.simulation
    t0 = plan.t0
    t_end = t0 + options.duration
    reference = ReferenceTable(plan, t0, t_end, options.reference_spacing)
    closed = ClosedFormHand(hand)
    gains = Gains.create(hand.nv, closed.n_parameters, Lambda=config.gains.Lambda, KD=config.gains.KD,
                         Gamma_inv=config.gains.Gamma_inv)
    loop = LoopByHand(hand, gains, reference)
    x0 = np.zeros(2 * hand.nv + loop.n_parameters)
    solution = solve_ivp(loop, (t0, t_end), x0, method="LSODA", rtol=rtol, atol=atol, dense_output=True)
    if not solution.success:
        raise SystemExit(f"solve_ivp failed: {solution.message}")
    grid = _grid(t0, t_end, options.output_rate)
    q = solution.sol(grid)[:hand.nv].T
    return time.perf_counter() - started, solution.t.size - 1, grid, q, solution


def _grid(t0: float, t_end: float, rate: float) -> np.ndarray:
    """The simulator's output grid (see prosthand.simulation.simulator.resample)."""
    n = int(math.floor((t_end - t0) * rate + 1e-9))
    grid = t0 + np.arange(n + 1) / rate
    return np.append(grid, t_end) if grid[-1] < t_end - 1e-12 else grid


# ------------------------------------------------------------------------------------------------
# prosthand runs
# ------------------------------------------------------------------------------------------------

def config_for(controller: str, params: str, duration: float | None, tolerance: float | None = None):
    base = SimulateConfig(controller=controller, params=params)
    changes = {}
    if duration is not None:
        changes["duration"] = duration
    if tolerance is not None:
        changes["tolerance"] = tolerance
    return replace(base, simulation=replace(base.simulation, **changes))


def max_deviation_deg(q, q_ref) -> float:
    return float(np.degrees(np.abs(np.asarray(q) - np.asarray(q_ref)).max()))


def controller_steps(hand: Hand, budget: dict) -> list[dict]:
    """One full-hand AdaptiveController.output call (standard, base) and its parts, us."""
    plan = paper_plan(hand)
    qd, qd_dot, qd_ddot = (x[0] for x in plan.sample(2.0))
    q, v = qd - 1e-3, qd_dot - 1e-2
    out = []
    for params in ("standard", "base"):
        law = build_controller(hand, SimulateConfig(params=params))
        state = law.dynamics.parameters()
        lam = law.gains.Lambda
        qr_dot, qr_ddot = qd_dot + lam * (qd - q), qd_ddot + lam * (qd_dot - v)
        step = measure(lambda: law.output(2.0, q, v, qd, qd_dot, qd_ddot, state), **budget)
        regressor = measure(lambda: law.dynamics.slotine_li_unchecked(q, v, qr_dot, qr_ddot), **budget)
        entry = {"params": params, "us_median": step.median_s * 1e6, "us_iqr": step.iqr_s * 1e6,
                 "regressor_us": regressor.median_s * 1e6, "bare_pinocchio_regressor_us": None}
        if params == "standard":  # the two calls of Hand.tracking_regressor: with gravity, and without
            still = gravity_free(hand.model)
            d_full, d_still = hand.model.createData(), still.createData()
            vp, vm, zero = 0.5 * (v + qr_dot), 0.5 * (qr_dot - v), np.zeros(hand.nv)
            reg = pin.computeJointTorqueRegressor
            bare = measure(lambda: (reg(hand.model, d_full, q, vp, qr_ddot), reg(still, d_still, q, vm, zero)),
                           **budget)
            entry["bare_pinocchio_regressor_us"] = bare.median_s * 1e6
        out.append(entry)
    return out


# ------------------------------------------------------------------------------------------------
# Report
# ------------------------------------------------------------------------------------------------

def targets(runs: list[Run], baseline: Run, steps: list[dict]) -> list[dict]:
    out = []
    for s in steps:
        out.append({"target": f"adaptive/{s['params']} controller step <= {TARGET_STEP_US:g} us",
                    "value": s["us_median"], "pass": bool(s["us_median"] <= TARGET_STEP_US)})
    for r in runs:
        out.append({"target": f"{r.name}: wall <= {TARGET_WALL_S:g} s", "value": r.wall_s,
                    "pass": bool(r.wall_s <= TARGET_WALL_S)})
        out.append({"target": f"{r.name}: deviation <= {TARGET_DEV_DEG:g} deg", "value": r.deviation_deg,
                    "pass": bool(r.deviation_deg <= TARGET_DEV_DEG)})
    for r in runs[:2]:
        speedup = baseline.wall_s / r.wall_s
        out.append({"target": f"{r.name}: >= {TARGET_SPEEDUP:g}x faster than the solve_ivp baseline",
                    "value": speedup, "pass": bool(speedup >= TARGET_SPEEDUP)})
    return out


def render(info, runs, baseline, steps, goals, settings) -> str:
    rows = [[r.name, f"{r.wall_s:.3f}", " ".join(f"{w:.3f}" for w in r.walls), str(r.steps),
             f"{r.duration / r.wall_s:.1f}", f"{r.deviation_deg:.2g}"] for r in runs + [baseline]]
    step_rows = [[f"adaptive/{s['params']}", f"{s['us_median']:.1f} ({s['us_iqr']:.2g})", f"{s['regressor_us']:.1f}",
                  "" if s["bare_pinocchio_regressor_us"] is None else f"{s['bare_pinocchio_regressor_us']:.1f}",
                  f"{s['us_median'] - (s['bare_pinocchio_regressor_us'] or 0.0):.1f}"
                  if s["bare_pinocchio_regressor_us"] is not None else ""] for s in steps]
    lines = [f"Closed loop: the paper's scenario, {settings['duration_s']:g} s simulated",
             f"machine: {machine_text(info)}",
             f"prosthand tolerance {settings['tolerance']:g} (SimulateConfig default); reference tolerance "
             f"{settings['reference_tolerance']:g}; baseline LSODA rtol {settings['baseline_rtol']:g}, atol "
             f"{settings['baseline_atol']:g} (hand-written loop against Pinocchio: largest relative difference "
             f"{settings['baseline_check']:.2g}); wall = median of {settings['repeats']}",
             f"baseline: {settings['baseline_evaluations']['nfev']} right-hand side calls, of which "
             f"{settings['baseline_evaluations']['njev']} finite-difference Jacobians", "",
             table(["run", "wall s", "walls s", "steps", "real-time factor", "max dev from reference, deg"], rows),
             "", "Full-hand adaptive controller step (one AdaptiveController.output call), us, median (IQR)", "",
             table(["law", "output()", "regressor call", "2 bare pin regressor calls", "output() - bare calls"],
                   step_rows)]
    if settings.get("reference_check"):
        lines += ["", f"Reference check: tolerance {REFERENCE_TOLERANCE:g} against {CHECK_TOLERANCE:g}", "",
                  table(["run", "max abs(q(1e-6) - q(3e-7)), deg"],
                        [[k, f"{v:.2g}"] for k, v in settings["reference_check"].items()])]
    lines += ["", "Targets", ""] + [f"{verdict(g['pass'])}  {g['target']}: {g['value']:.3g}" for g in goals]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the JSON document on stdout (tables on stderr)")
    parser.add_argument("--quick", action="store_true", help="smoke run: 0.1 s simulated, one repeat")
    parser.add_argument("--check-reference", action="store_true",
                        help=f"also run every configuration at tolerance {CHECK_TOLERANCE:g}")
    parser.add_argument("--baseline-rtol", type=float, default=BASELINE_RTOL)
    parser.add_argument("--baseline-atol", type=float, default=BASELINE_ATOL)
    args = parser.parse_args(argv)
    duration = 0.1 if args.quick else None
    reference_tolerance = 1e-5 if args.quick else REFERENCE_TOLERANCE
    repeats = 1 if args.quick else 3
    budget = {"min_states": 20, "min_samples": 5} if args.quick else {"min_states": 1000, "min_samples": 100}
    hand = load_hand()
    rng = np.random.default_rng(20110505)
    info = machine()
    settings = {"duration_s": config_for("adaptive", "standard", duration).simulation.duration,
                "tolerance": SimulateConfig().simulation.tolerance, "reference_tolerance": reference_tolerance,
                "baseline_rtol": args.baseline_rtol, "baseline_atol": args.baseline_atol, "repeats": repeats,
                "baseline_check": check_baseline(hand, rng), "reference_check": {}}
    runs, references = [], {}
    for name, controller, params in RUNS:
        reference = run(hand, config_for(controller, params, duration, reference_tolerance)).result
        references[name] = reference
        if args.check_reference:
            finer = run(hand, config_for(controller, params, duration, CHECK_TOLERANCE)).result
            settings["reference_check"][name] = max_deviation_deg(reference.q, finer.q)
        config = config_for(controller, params, duration)
        outcomes = []

        def timed_run():
            started = time.perf_counter()
            outcomes.append(run(hand, config))
            return time.perf_counter() - started

        wall, walls = median_of(repeats, timed_run)
        result = outcomes[-1].result
        runs.append(Run(name, wall, walls, int(result.metadata["steps"]), config.simulation.duration,
                        max_deviation_deg(result.q, reference.q)))
    config = config_for("adaptive", "base", duration)
    solved = []

    def timed_baseline():
        solved.append(run_baseline(hand, config, args.baseline_rtol, args.baseline_atol))
        return solved[-1][0]

    wall, walls = median_of(repeats, timed_baseline)
    _, steps, grid, q, solution = solved[-1]
    settings["baseline_evaluations"] = {"nfev": int(solution.nfev), "njev": int(solution.njev)}
    reference = references["adaptive/base"]
    if not np.allclose(grid, reference.t, rtol=0, atol=1e-12):
        raise SystemExit("the baseline's output grid differs from the simulator's")
    baseline = Run(BASELINE_NAME, wall, walls, steps, config.simulation.duration, max_deviation_deg(q, reference.q))
    steps_us = controller_steps(hand, budget)
    goals = targets(runs, baseline, steps_us)
    document = {"machine": info, "runs": [r.row() for r in runs + [baseline]], "controller_step": steps_us,
                "targets": goals, "settings": settings}
    emit(document, render(info, runs, baseline, steps_us, goals, settings), args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
