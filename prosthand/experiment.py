"""Assemble and run a configured experiment: plant, plan, controller, simulation.

This is what ``prosthand simulate`` runs, as a Python API::

    from prosthand import load_hand
    from prosthand.experiment import run
    outcome = run(load_hand())            # the paper's scenario
    outcome.result.metrics()              # per joint: errors, settle time, peak torque

The plant is the URDF's model with the configured perturbation; the controller
is built from the URDF's model as given, the nominal one, which the perturbation
leaves untouched: the adaptive law uses only its regressor's structure (never its
parameter values: it starts from pi_hat = 0), and computed torque uses its
parameters, wrong by the perturbation, unless ``config.model == "true"`` hands it
the perturbed plant's own model (the ideal, known-parameter baseline).
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
import platform
import subprocess
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .config import SimulateConfig
from .control import AdaptiveController, ComputedTorqueController, Controller, Gains, PDController
from .control.adaptive import RegressorDynamics
from .control.base import _positive
from ._reading import expect_type
from .errors import ChainError, ConfigError, InputError, URDFError
from .identification import CONSISTENT_LAWS, build_law
from .model import Hand, default_urdf_path
from .fingertips import PLAN_OPTIONS, fingertip_plan, plan_options
from .planning import PAPER, JointCubicPlan, JointPlan, PaperScenario, paper_plan
from .simulation import SimulationOptions, SimulationResult, check_simulation, perturbed_hand, simulate

__all__ = ["Outcome", "Experiment", "assemble", "build_plan", "build_controller", "run", "package_versions", "source_commit",
           "identifiable_estimates"]


@dataclass(frozen=True)
class Outcome:
    """A finished run: the result, and what produced it.

    Attributes:
        result: The :class:`~prosthand.simulation.SimulationResult`.
        plan: The joint plan tracked. scenario: "paper", "fingertip" or "joint-cubic".
        plant: The true (perturbed) model. controller: The law.
    """

    result: SimulationResult
    plan: JointPlan
    scenario: str
    plant: Hand
    controller: Controller


def build_plan(hand: Hand, config: SimulateConfig) -> tuple[JointPlan, str]:
    """The paper's task-space plan when the hand has the paper's digits, else a joint-space cubic;
    ``[plan] kind = "fingertip"``: a fingertip plan (:mod:`prosthand.fingertips`) on any hand.

    The joint-space cubic goes from 25 % to 75 % of every joint's range over the
    plan's [t0, tf] (inside the limits by construction); the plant starts at its start.
    It takes only ``plan.t0`` and ``plan.tf``: digit tables are refused on such a hand.

    Raises:
        InputError: `hand` is not a Hand or `config` not a SimulateConfig.
        ConfigError: A ``[plan]`` key that is neither t0, tf nor a digit of `hand` (``plan.pinky``),
            or digit tables on a hand that gets the joint-space cubic; a bad plan value.
        WorkspaceError: A target of the paper's plan out of reach.
    """
    _check_arguments(hand, config)
    kind, ik, limits = plan_options(config.plan)  # [plan] kind, ik, limits: prosthand.fingertips
    table = {key: value for key, value in config.plan.items() if key not in PLAN_OPTIONS}
    digits = [key for key in table if key not in ("t0", "tf")]
    unknown = [key for key in digits if key not in hand.digits]
    if unknown:  # before the tables are read: a typo is named as such, not as its missing keys
        raise ConfigError(f"plan.{unknown[0]}", f"unknown key; expected t0, tf or a digit of {hand.urdf_path} "
                          f"({', '.join(hand.digits)}), or kind, ik, limits", unknown[0])
    if kind == "fingertip":
        return fingertip_plan(hand, config.plan), "fingertip"
    scenario = PaperScenario.from_dict(table, base=PAPER) if table else PAPER
    if kind != "joint-cubic" and set(scenario.digits) <= set(hand.digits):
        try:
            return paper_plan(hand, scenario, ik=ik, limits=limits), "paper"
        except ChainError:
            if table or kind == "paper":
                raise
    if kind == "paper":
        raise ConfigError("plan.kind", f"{hand.urdf_path} lacks the paper's digits "
                          f"({', '.join(d for d in PAPER.digits if d not in hand.digits)}); use kind = "
                          "\"fingertip\" or \"joint-cubic\"", kind)
    missing = [d for d in PAPER.digits if d not in hand.digits]
    reason = (f"it lacks the paper's digit(s) {', '.join(missing)}" if missing
              else "its digits are not planar chains")
    options = [key for key in ("ik", "limits") if key in config.plan]
    if options:  # not silently dropped: they would choose nothing here
        raise ConfigError(f"plan.{options[0]}", f"chooses how the paper's plan is solved, and {hand.urdf_path} gets "
                          f"a joint-space cubic instead ({reason}); set plan.kind = \"fingertip\" for a fingertip "
                          "plan (numerical IK; limits = respect by default)", config.plan[options[0]])
    if digits:
        raise ConfigError(f"plan.{digits[0]}", f"digit targets need the paper's task-space plan, and {hand.urdf_path} "
                          f"gets a joint-space cubic instead ({reason}), which takes only plan.t0 and plan.tf; "
                          "for fingertip targets (x, y, z in the hand's root frame) set plan.kind = \"fingertip\"",
                          digits[0])
    lo, hi = hand.lower, hand.upper
    return JointCubicPlan(hand.joint_names, lo + 0.25 * (hi - lo), lo + 0.75 * (hi - lo),
                          scenario.t0, scenario.tf), "joint-cubic"


def build_controller(hand: Hand, config: SimulateConfig) -> Controller:
    """The configured law on `hand` (the adaptive law uses only its structure).

    Raises:
        InputError: `hand` is not a Hand or `config` not a SimulateConfig.
        ConfigError: A gain of the wrong length or out of range.

    ``params = "base"`` uses the closed-form base set where every digit is a planar chain
    (:class:`~prosthand.dynamics.ClosedFormHand`), else the numerical one
    (:class:`~prosthand.dynamics.NumericalBase`).
    """
    _check_arguments(hand, config)
    g = config.gains
    if config.controller == "pd":  # default: the adaptive law's feedback K_D r without its model
        kd = _positive("gains.KD", g.KD, hand.nv)
        kp = g.Kp if g.Kp is not None else kd * _positive("gains.Lambda", g.Lambda, hand.nv)
        return PDController(hand.nv, Kp=kp, Kd=g.Kv if g.Kv is not None else kd)
    if config.controller == "computed-torque":
        return ComputedTorqueController(hand, Lambda=g.Lambda, Kp=g.Kp, Kv=g.Kv)
    if config.controller in CONSISTENT_LAWS:  # natural and composite laws: prosthand.identification
        return build_law(hand, config)
    dynamics = _base_dynamics(hand) if config.params == "base" else hand
    gains = Gains.create(hand.nv, dynamics.n_parameters, Lambda=g.Lambda, KD=g.KD, Gamma_inv=g.Gamma_inv)
    return AdaptiveController(dynamics, gains)


def package_versions() -> dict[str, str]:
    """Versions of Python and the packages a run depends on (read once per process)."""
    return dict(_package_versions())


@functools.lru_cache(maxsize=1)
def _package_versions() -> tuple[tuple[str, str], ...]:
    out = [("python", platform.python_version())]
    for name in ("prosthand", "pin", "numpy", "example-robot-data", "meshcat", "matplotlib"):
        try:
            out.append((name, importlib.metadata.version(name)))
        except importlib.metadata.PackageNotFoundError:
            out.append((name, "not installed"))
    return tuple(out)


@functools.lru_cache(maxsize=1)
def source_commit() -> str | None:
    """The git commit (40 hex digits) of the prosthand checkout this process imports, or ``None``.

    ``None`` when prosthand is not imported from a git checkout of its own (an installed wheel,
    even one inside someone else's repository), when git is missing or slow (2 s), or when git
    refuses the folder: a run never fails over it. Read once per process; uncommitted changes
    are not detected (the commit says which version the code started from).
    """
    package = Path(__file__).resolve().parent
    env = {k: v for k, v in os.environ.items() if not k.startswith("GIT_")}  # no GIT_DIR pointing elsewhere
    try:
        proc = subprocess.run(["git", "-C", str(package), "rev-parse", "--show-toplevel", "HEAD"], env=env,
                              stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                              timeout=2.0, check=False, text=True)
    except (OSError, subprocess.SubprocessError, ValueError):
        return None
    lines = proc.stdout.split("\n")
    if proc.returncode != 0 or len(lines) < 2 or len(lines[1]) != 40:
        return None
    try:  # the checkout must be prosthand's own: its top holds this package
        own = (Path(lines[0]) / package.name).resolve() == package
    except OSError:
        return None
    return lines[1] if own else None


@dataclass(frozen=True)
class Experiment:
    """A configured run, assembled and checked, not yet simulated (:func:`assemble`; :meth:`run` simulates).

    Attributes:
        hand: The nominal model (the URDF as given). plant: The true (perturbed) model.
        plan: The joint plan. scenario: "paper" or "joint-cubic". controller: The law.
        options: The simulation options (the joint cubic's start filled in). config: What was asked.
        metadata: What is stored with the result.
    """

    hand: Hand
    plant: Hand
    plan: JointPlan
    scenario: str
    controller: Controller
    options: SimulationOptions
    config: SimulateConfig
    metadata: dict

    def run(self, progress: Callable[[float], None] | None = None) -> Outcome:
        """Simulate; `progress` is called with the completed fraction (0..1) about a hundred times.

        Raises:
            SimulationError: The run failed (its ``partial`` holds the results so far).
        """
        _check_progress(progress)
        result = simulate(self.plant, self.controller, self.plan, self.options, self.config.plant,
                          progress=progress, metadata=self.metadata)
        return Outcome(result, self.plan, self.scenario, self.plant, self.controller)


def assemble(hand: Hand, config: SimulateConfig = SimulateConfig()) -> Experiment:
    """Build the plant, plan and controller of `config` on `hand`, and make every check of the run but the run.

    The plant is `hand` perturbed by ``config.plant.perturbation``; the controller is built on
    `hand` itself (``config.model = "nominal"``) or, for computed torque with ``model = "true"``,
    on the plant (see the module docstring). What can be refused before simulating is refused
    here (names of digits and bodies, gains, budgets of the simulation), so that a caller can
    check a run before it touches anything (``prosthand simulate`` does, before its output folder).

    Raises:
        InputError: `hand` is not a Hand or `config` not a SimulateConfig.
        ConfigError: An invalid option for this hand.
    """
    _check_arguments(hand, config)
    plant = perturbed_hand(hand, config.plant.perturbation)
    plan, scenario = build_plan(hand, config)
    # The adaptive law gets the URDF's structure (it never reads its values); computed torque
    # gets the nominal URDF (the honest baseline) or, with model = "true", the perturbed plant.
    controller = build_controller(plant if config.model == "true" else hand, config)
    options = config.simulation
    if scenario in ("joint-cubic", "fingertip") and options.q0 is None:
        options = replace(options, q0=tuple(plan.sample(plan.t0)[0][0]))
    check_simulation(plant, controller, plan, options, config.plant)
    metadata = {"scenario": scenario, "params": config.params if config.controller == "adaptive" else None,
                "urdf": _urdf_record(hand), "config": config.to_dict(), "versions": package_versions(),
                "commit": source_commit(),
                "true_state": _true_state(plant, config)}
    return Experiment(hand, plant, plan, scenario, controller, options, config, metadata)


def run(hand: Hand, config: SimulateConfig = SimulateConfig(), *,
        progress: Callable[[float], None] | None = None) -> Outcome:
    """Build the plant, plan and controller of `config` on `hand` and simulate: ``assemble(hand, config).run()``.

    Args:
        hand: The model (``prosthand.load_hand()``). config: What to run (``load_config(path)``).
        progress: Called with the completed fraction (0..1) about a hundred times.

    Raises:
        InputError: `hand` is not a Hand, `config` not a SimulateConfig or `progress` not callable.
        ConfigError: An invalid option for this hand. SimulationError: the run failed
            (its ``partial`` holds the results so far).
    """
    _check_progress(progress)  # before the assembly: a wrong argument costs nothing
    return assemble(hand, config).run(progress)


def _check_progress(progress) -> None:
    if progress is not None and not callable(progress):
        raise InputError("progress", f"expected a function of the completed fraction, got {type(progress).__name__}",
                         progress)


def _check_arguments(hand: Hand, config: SimulateConfig) -> None:
    expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
    expect_type("config", config, SimulateConfig, "a SimulateConfig (prosthand.config.load_config(path), or "
                "SimulateConfig() for the paper's scenario)")


def _urdf_record(hand: Hand) -> str:
    """The URDF to record with results: "" for the embedded hand (portable across machines)."""
    try:
        embedded = Path(hand.urdf_path).resolve() == default_urdf_path().resolve()
    except (OSError, URDFError):
        embedded = False
    return "" if embedded else str(Path(hand.urdf_path).resolve())


def _true_state(plant: Hand, config: SimulateConfig) -> np.ndarray:
    if config.controller != "adaptive":
        return np.zeros(0)
    return _base_dynamics(plant).parameters() if config.params == "base" else plant.parameters()


def _base_dynamics(hand: Hand) -> RegressorDynamics:
    """The base-parameter backend: the closed form where every digit is a planar chain, else the numerical
    base set (:class:`~prosthand.dynamics.numerical_base.NumericalBase`, QR of the seeded stacked regressor;
    the regressor does not depend on the inertial parameters, so a perturbed plant gets the same base set)."""
    from .dynamics import ClosedFormHand, NumericalBase

    try:
        return ClosedFormHand(hand)
    except ChainError:
        return NumericalBase(hand)


def identifiable_estimates(result: SimulationResult, hand: Hand) -> tuple[list[str], np.ndarray, np.ndarray] | None:
    """The identifiable parameter combinations (the closed-form base parameters) over time, and their truth.

    For ``params = "base"`` these are the estimates themselves; for ``"standard"``
    they are ``K pi_hat`` with the base map K of the full structural base set (3 per
    link, ``ClosedFormHand(hand, lateral=True).base_map()``), which is exact for any
    standard vector: the estimate's first moments across the links show too.

    Returns:
        (names, history (N, k), true (k,)), or ``None`` when nothing was estimated or
        the hand has no planar closed form (e.g. the Allegro hand).

    Raises:
        InputError: `result` is not a SimulationResult or `hand` not a Hand.
    """
    expect_type("result", result, SimulationResult, "a SimulationResult (run(hand, config).result)")
    expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
    if result.state.size == 0 or result.true_state.size == 0:
        return None
    from .dynamics import ClosedFormHand

    standard = result.metadata.get("params") == "standard"
    try:
        closed = ClosedFormHand(hand, lateral=True if standard else None)
    except ChainError:
        return None
    history, true = result.state, result.true_state
    if standard:
        k = closed.base_map()
        history, true = history @ k.T, k @ true
    return closed.parameter_names(), history, true
