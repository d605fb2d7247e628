"""Closed-loop simulation: a controller tracking a joint plan on the Pinocchio plant.

Continuous-time control (the default, as in the paper) integrates plant and
controller state together with the IMEX scheme of :mod:`.integrator` (or, with
``method = "scipy-radau"``, scipy's Radau IIA on :class:`~.closed_loop.ClosedLoop` with tight
tolerances: the slow reference the IMEX integrator is checked against). Sampled
control evaluates the law at a fixed rate, holds the torque (zero-order hold),
updates the controller state by its forward-Euler discretisation, and integrates
the plant between samples with RK4 (with the torque held, the plant alone is not
stiff); :func:`sampled_stability` warns when the gains are unstable at that rate.

A non-finite state or a blow-up stops the run with a :class:`SimulationError`
naming the time and the joint, carrying the results so far in ``partial``.

Budgets. A run that could only end after hours or by exhausting memory is refused
before it starts, with a :class:`ConfigError` naming the option: at most
:data:`MAX_STEPS` integration steps (``duration / fixed_step``, ``duration / max_step``),
control periods (``duration * rate``), plant substeps of sampled control, or
reference knots (``duration / reference_spacing``); each of the run's tables (the
reference, the noise grid, the step log, the results) within :data:`MAX_ARRAY_BYTES`;
the duration in [:data:`MIN_DURATION`, :data:`MAX_DURATION`], the tolerances at least
:data:`MIN_TOLERANCE`, the initial state within :data:`MAX_INITIAL_ANGLE` and
``max_speed``. An adaptive run whose steps outgrow the log's budget stops with a
:class:`SimulationError` (its results so far kept). The numerical core runs with numpy's
floating-point warnings off: every non-finite torque, acceleration or state it meets is
detected and reported with the time, the joint and the values around it.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pinocchio as pin

from .._arrays import numbers
from ..control import Controller
from ..control.base import checked_initial_state
from .._deprecation import warn_renamed
from .._reading import expect_type
from ..errors import ConfigError, InputError, SimulationError
from ..model import Hand
from . import integrator as ars
from .closed_loop import ClosedLoop
from .plant import PlantOptions
from .reference import ReferenceTable, sample_checked
from .result import SimulationResult

__all__ = ["SimulationOptions", "METHODS", "RADAU_RTOL", "RADAU_ATOL", "JointReference", "simulate", "check_simulation", "sampled_stability", "SampledControlWarning",
           "MIN_DURATION", "MAX_DURATION", "MIN_TOLERANCE", "MIN_STEP", "MAX_STEPS", "MAX_ARRAY_BYTES",
           "MAX_INITIAL_ANGLE", "MAX_SPEED"]


_STABILITY_EVERY = 200  # control periods between the sampled loop's stability checks

MIN_DURATION = 1e-6
"""Shortest simulated time, s: the reference table's derivatives divide by the square of its knot spacing
(at most the duration), which overflows at 1e-300 s; a microsecond is shorter than any step the loop needs."""
MAX_DURATION = 1e5
"""Longest simulated time, s (about 28 hours; the default largest step, 0.1 s, makes it 1e6 steps)."""
MIN_TOLERANCE = 1e-10
"""Smallest local error tolerance, rad (and rad/s for ``tolerance / velocity_scale``): at 1e-10 the paper's
transient already takes about 2 minutes per 0.5 s simulated (234 000 steps, measured); 1e-15 would take days."""
MIN_STEP = 1e-12
"""Smallest step, s: an adaptive step rejected below it is an underflow (see the run's error)."""
MAX_STEPS = 2_000_000
"""Most integration steps, control periods or plant substeps of one run (a run of tens of minutes)."""
MAX_ARRAY_BYTES = 2**30
"""Memory budget of each table a run allocates (reference, noise grid, step log, results), bytes."""
MAX_INITIAL_ANGLE = 1e3
"""Largest |q0| entry, rad (m for a prismatic joint): far beyond any joint's range (the plant has no joint
stops), and where an angle's round-off is still 1e-13 rad."""
MAX_SPEED = 1e8
"""Largest ``max_speed``, rad/s (1.6e7 turns per second: any faster joint is a blow-up)."""
_OUTPUT_SAMPLES = 5e7  # most samples of the output or noise grids (before the memory estimate of each)
_DEFAULT_PLANT = PlantOptions()


class SampledControlWarning(UserWarning):
    """The gains are unstable (or nearly) at the requested control rate."""


class JointReference(Protocol):
    """What the simulator needs of a plan (``prosthand.planning.JointPlan`` has it)."""

    t0: float
    tf: float

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


METHODS = ("imex", "scipy-radau")
"""The integrators of continuous control (``SimulationOptions.method``)."""
RADAU_RTOL, RADAU_ATOL = 1e-9, 1e-11
"""Tolerances of ``method = "scipy-radau"`` (relative; absolute, rad, rad/s and the state's units): far
below the IMEX default's deviation from converged runs (0.0024 deg, 4e-5 rad)."""


@dataclass(frozen=True)
class SimulationOptions:
    """How to integrate.

    Attributes:
        duration: Simulated time, s (from the plan's t0), in [MIN_DURATION, MAX_DURATION]; the options'
            step, period, knot and sample counts are checked against the module's budgets.
        dt: Sampled control only: the largest plant substep (RK4) within a control period, s.
        control: ``"continuous"`` or ``"sampled"``.
        method: The integrator of continuous control: ``"imex"`` (the default, :mod:`.integrator`) or
            ``"scipy-radau"``: ``scipy.integrate.solve_ivp(method="Radau")`` on
            :class:`~prosthand.simulation.ClosedLoop` with its analytic Jacobian, at :data:`RADAU_RTOL`
            and :data:`RADAU_ATOL` (of the step options only initial_step and max_step apply; no
            measurement noise, no fixed_step): a reference, about fifteen times slower, that the tests
            cross-check the IMEX integrator against.
        rate: Control rate for sampled control, Hz.
        seed: Seed of the measurement-noise generator.
        noise_rate: Continuous control: the measurement noise is drawn on a grid at this
            rate (Hz) and interpolated in between by a C1 cubic (band-limited to about half this
            rate, independent of the steps): a sensor sampled at this rate behind its anti-alias filter.
        q0: (nv,) initial joint angles, rad (default zeros, the paper's), |q0| <= MAX_INITIAL_ANGLE;
            v0: (nv,) rad/s, below max_speed.
        max_speed: A joint speed above this (rad/s) is a blow-up (at most MAX_SPEED).
        tolerance: Local error tolerance of the adaptive step (continuous control, >= MIN_TOLERANCE), on
            the embedded IMEX Euler estimate: `tolerance` rad on q and
            `tolerance / velocity_scale` rad/s on q_dot (filtered through the stage solve),
            per step. The defaults keep the paper's 20 s scenario within 0.0024 deg of a
            converged run with standard parameters, 0.0072 deg with base parameters, 0.0054 deg
            under computed torque (``benchmarks/bench_closed_loop.py`` measures it).
        velocity_scale: See `tolerance`, s.
        velocity_rtol: Relative part of the velocity tolerance: joint k's velocity error is
            measured against tolerance / velocity_scale + velocity_rtol |q_dot_k| (the initial
            transient's tens of rad/s; 7-9 % fewer steps on the paper's scenario at 3e-3, the
            same base-parameter deviation, 0.0024 instead of 0.0014 deg with standard
            parameters). 0 for absolute tolerances only.
        initial_step, max_step: Step size bounds, s. max_growth: largest step growth factor.
        fixed_step: If set, integrate with this fixed step (s) and no error control
            (for convergence studies and bitwise comparisons; continuous control only).
        jacobian_every: Steps between refreshes of the law's torque Jacobian in q_dot, the
            stiff one (it is also refreshed after every rejected step). Staler ones cost
            accuracy in the base-parameter transient that the error estimate does not see
            (0.009 deg at 10, 0.012 at 20).
        position_jacobian_every: Steps between refreshes of the torque Jacobian in q (on the
            paper's scenario a Jacobian in q from the first step alone gives the same accuracy).
        reference_spacing: Knot spacing of the tabulated reference, s.
        output_rate: Rate of the uniform time grid the result is resampled on, Hz (default 50: five
            samples per closed-loop time constant 1/Lambda = 0.1 s, what the plots need; the peak
            torque is taken over every step, not the grid; a finer grid costs memory and file size,
            about 1 MB of output files per 10 Hz on the paper's 20 s).
    """

    duration: float = 20.0
    dt: float = 1e-3
    control: str = "continuous"
    method: str = "imex"
    rate: float = 1000.0
    seed: int = 0
    noise_rate: float = 1000.0
    q0: tuple[float, ...] | None = None
    v0: tuple[float, ...] | None = None
    max_speed: float = 1e4
    tolerance: float = 7e-5
    velocity_scale: float = 0.003
    velocity_rtol: float = 3e-3
    initial_step: float = 1e-5
    max_step: float = 0.1
    max_growth: float = 2.0
    fixed_step: float | None = None
    jacobian_every: int = 5
    position_jacobian_every: int = 20
    reference_spacing: float = 0.02
    output_rate: float = 50.0

    def __post_init__(self) -> None:
        for key in ("duration", "dt", "rate", "max_speed", "tolerance", "velocity_scale", "initial_step",
                    "max_step", "max_growth", "reference_spacing", "output_rate", "noise_rate"):
            value = getattr(self, key)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"simulation.{key}", f"expected a positive number, got {value!r}", value)
        rtol = self.velocity_rtol
        if isinstance(rtol, bool) or not (isinstance(rtol, (int, float)) and math.isfinite(rtol) and rtol >= 0):
            raise ConfigError("simulation.velocity_rtol", f"expected a number >= 0, got {rtol!r}", rtol)
        if self.control not in ("continuous", "sampled"):
            raise ConfigError("simulation.control", f"expected 'continuous' or 'sampled', got {self.control!r}",
                              self.control)
        if self.method not in METHODS:
            raise ConfigError("simulation.method", f"expected one of {', '.join(map(repr, METHODS))}, got "
                              f"{self.method!r}", self.method)
        if self.method == "scipy-radau" and (self.control != "continuous" or self.fixed_step is not None):
            key, value = ("control", self.control) if self.control != "continuous" else ("fixed_step", self.fixed_step)
            raise ConfigError(f"simulation.{key}", f"{value!r} is for the imex integrator; method 'scipy-radau' "
                              "integrates continuous control with its own adaptive steps", value)
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ConfigError("simulation.seed", f"expected an integer >= 0, got {self.seed!r}", self.seed)
        for key in ("jacobian_every", "position_jacobian_every"):
            every = getattr(self, key)
            if isinstance(every, bool) or not isinstance(every, int) or every < 1:
                raise ConfigError(f"simulation.{key}", f"expected an integer >= 1, got {every!r}", every)
        step = self.fixed_step
        if step is not None and (isinstance(step, bool) or not isinstance(step, (int, float))
                                 or not 0 < step <= self.duration):
            raise ConfigError("simulation.fixed_step", f"expected a step in (0, duration], got {self.fixed_step!r}",
                              self.fixed_step)
        if self.max_speed > MAX_SPEED:
            raise ConfigError("simulation.max_speed", f"{self.max_speed:g} rad/s is above {MAX_SPEED:g} rad/s",
                              self.max_speed)
        if self.max_growth <= 1.0:
            raise ConfigError("simulation.max_growth", f"expected a factor > 1, got {self.max_growth}",
                              self.max_growth)
        self._check_ranges()
        self._check_counts()
        if self.control == "sampled":
            periods = self.duration * self.rate
            if abs(periods - round(periods)) > 1e-9 * max(1.0, periods) or round(periods) < 1:
                raise ConfigError("simulation.duration", f"{self.duration} s is not a whole number of control "
                                  f"periods at {self.rate:g} Hz", self.duration)
            if self.dt > 1.0 / self.rate * 1.000001 and self.dt > self.duration:
                raise ConfigError("simulation.dt", f"{self.dt} s is longer than the duration {self.duration} s",
                                  self.dt)
        for key in ("q0", "v0"):
            value = getattr(self, key)
            if value is not None:
                self._check_initial(key, numbers(f"simulation.{key}", value, ConfigError))

    def _check_ranges(self) -> None:
        """Values that make a run meaningless or endless whatever the hand."""
        if not MIN_DURATION <= self.duration <= MAX_DURATION:
            raise ConfigError("simulation.duration", f"{self.duration:g} s is outside [{MIN_DURATION:g}, "
                              f"{MAX_DURATION:g}] s", self.duration)
        if self.tolerance < MIN_TOLERANCE:
            raise ConfigError("simulation.tolerance", f"{self.tolerance:g} is below the smallest tolerance "
                              f"{MIN_TOLERANCE:g} (the run would take hours)", self.tolerance)
        if self.tolerance / self.velocity_scale < MIN_TOLERANCE:
            raise ConfigError("simulation.velocity_scale", f"{self.velocity_scale:g} s makes the velocity tolerance "
                              f"{self.tolerance / self.velocity_scale:g} rad/s, below {MIN_TOLERANCE:g}",
                              self.velocity_scale)
        if self.initial_step < MIN_STEP:
            raise ConfigError("simulation.initial_step", f"{self.initial_step:g} s is below the smallest step "
                              f"{MIN_STEP:g} s", self.initial_step)

    def _check_counts(self) -> None:
        """The steps (or periods) and samples the options imply, each under its budget."""
        duration = self.duration
        if self.control == "continuous":
            step_key, step = ("fixed_step", self.fixed_step) if self.fixed_step else ("max_step", self.max_step)
            counts = [("output_rate", duration * self.output_rate, _OUTPUT_SAMPLES, "output samples"),
                      (step_key, duration / step, MAX_STEPS, "steps (at least)"),
                      ("reference_spacing", duration / self.reference_spacing, MAX_STEPS, "reference knots"),
                      ("noise_rate", duration * self.noise_rate, _OUTPUT_SAMPLES, "noise samples")]
        else:
            periods = duration * self.rate
            counts = [("rate", periods, MAX_STEPS, "control periods"),
                      ("dt", periods * math.ceil(1.0 / (self.rate * self.dt) - 1e-9), MAX_STEPS, "plant substeps")]
        for key, count, limit, what in counts:
            if count > limit:
                raise ConfigError(f"simulation.{key}", f"{getattr(self, key):g} makes {count:.3g} {what} in "
                                  f"{duration:g} s; more than {limit:.3g} are refused", getattr(self, key))

    def _check_initial(self, key: str, value: np.ndarray) -> None:
        """q0 within MAX_INITIAL_ANGLE, v0 below max_speed (NaN is outside both)."""
        if key == "q0":
            outside = ~(np.abs(value) <= MAX_INITIAL_ANGLE)
            expected = f"finite angles of magnitude at most {MAX_INITIAL_ANGLE:g} rad (m for a prismatic joint)"
        else:
            outside = ~(np.abs(value) < self.max_speed)
            expected = f"finite speeds below max_speed = {self.max_speed:g} rad/s"
        if outside.any():
            k = int(np.flatnonzero(outside.ravel())[0])
            raise ConfigError(f"simulation.{key}", f"entry {k} is {value.ravel()[k]:g}; expected {expected}",
                              value.tolist())


def _initial(key: str, value, nv: int) -> np.ndarray:
    if value is None:
        return np.zeros(nv)
    a = numbers(f"simulation.{key}", value, ConfigError)
    if a.shape != (nv,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"simulation.{key}", f"expected {nv} finite numbers (one per joint), got shape {a.shape}",
                          value)
    return a


class _Log:
    """Time histories at the accepted steps (or control instants), appended row by row."""

    def __init__(self, nv: int, ns: int) -> None:
        self.nv, self.ns = nv, ns
        self.rows: list[tuple] = []
        self.metadata: dict = {}
        self.on_grid = False  # rows on the output grid already (no resampling)
        self.tau_peak: np.ndarray | None = None  # (nv,) peak |tau| over steps not in the rows, N m

    def add(self, t, q, v, tau, state) -> None:
        self.rows.append((t, q, v, tau, state))

    def arrays(self) -> dict[str, np.ndarray]:
        if not self.rows:
            return {"t": np.zeros(0), **{k: np.zeros((0, self.nv)) for k in ("q", "v", "tau")},
                    "state": np.zeros((0, self.ns))}
        cols = list(zip(*self.rows))
        return {"t": np.array(cols[0]), "q": np.array(cols[1]), "v": np.array(cols[2]), "tau": np.array(cols[3]),
                "state": np.array(cols[4]).reshape(len(self.rows), self.ns)}


def resample(arrays: dict[str, np.ndarray], rate: float) -> dict[str, np.ndarray]:
    """Histories at non-uniform steps -> a uniform grid at `rate` Hz (the last step's time included).

    q is interpolated by cubic Hermite with q_dot (third-order accurate), q_dot by cubic
    Hermite with its own second-order differences over the steps (``np.gradient``), torque
    and state linearly. Not with the plant's acceleration at the steps: the stiff loop's
    fast mode makes it the derivative of a state a hair off the slow manifold (measured:
    about 10 rad/s^2 away from the plan's acceleration after the transient, where a tight
    run has 1), which would put bumps of ~0.06 rad/s into q_dot between the steps.
    """
    t = arrays["t"]
    if t.size < 2:
        return dict(arrays)
    n = int(math.floor((t[-1] - t[0]) * rate + 1e-9))
    grid = t[0] + np.arange(n + 1) / rate
    if grid[-1] < t[-1] - 1e-12:
        grid = np.append(grid, t[-1])
    i = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, t.size - 2)
    h = (t[i + 1] - t[i])[:, None]
    s = ((grid - t[i])[:, None]) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2

    def hermite(p, dp):
        return h00 * p[i] + h10 * h * dp[i] + h01 * p[i + 1] + h11 * h * dp[i + 1]

    def linear(x):  # x[i] + s (x[i + 1] - x[i]), the differences taken on the (few) steps
        out = np.diff(x, axis=0)[i]
        out *= s
        out += x[i]
        return out

    dv = np.gradient(arrays["v"], t, axis=0, edge_order=2 if t.size > 2 else 1)
    return {"t": grid, "q": hermite(arrays["q"], arrays["v"]), "v": hermite(arrays["v"], dv),
            "tau": linear(arrays["tau"]), "state": linear(arrays["state"])}


def simulate(plant_hand: Hand, controller: Controller, plan: JointReference,
             options: SimulationOptions = SimulationOptions(), plant_options: PlantOptions = _DEFAULT_PLANT, *,
             progress: Callable[[float], None] | None = None, metadata: dict | None = None,
             plant: PlantOptions | None = None) -> SimulationResult:
    """Run `controller` on the plant `plant_hand` (already perturbed; the controller never sees it).

    Args:
        plant_hand: The true model (see :func:`~prosthand.simulation.plant.perturbed_hand`).
        controller: Any :class:`~prosthand.control.Controller`.
        plan: The joint reference (``sample(t) -> q_desired, q_dot_desired, q_ddot_desired``, each (N, nv)).
        options: Step, duration, control mode, integrator, seed, initial state.
        plant_options: Disturbance, noise and torque limits (:class:`PlantOptions`).
        plant: Deprecated name of `plant_options` (a DeprecationWarning until the next release; giving both is
            an InputError).
        progress: Called with the completed fraction (0..1) about a hundred times.
        metadata: Extra JSON-able entries stored with the result.

    Returns:
        The :class:`SimulationResult`: continuous control resampled on a uniform grid at
        ``options.output_rate`` (the peak torque is over every step), sampled control
        logged every control period.

    Raises:
        SimulationError: A non-finite state or a blow-up; ``partial`` holds the run so far.
        ConfigError: Options over a budget for this hand (see the module docstring), a controller
            for another number of joints, or ``method = "scipy-radau"`` with measurement noise or without scipy.
        InputError: An argument of the wrong type, or a plan whose references are non-finite or of
            another shape.
    """
    from ..plants import Plant  # lazily (prosthand.plants uses this package's results)

    if isinstance(plant_hand, Plant):  # a plant object (MuJoCo's contact plant, ...): its own sampled loop
        from ..plants.loop import simulate_plant

        return simulate_plant(plant_hand, controller, plan, options, None if plant_options is _DEFAULT_PLANT
                              else plant_options, progress=progress, metadata=metadata)
    plant = _plant_options(plant_options, plant, "simulate")
    t0, q0, v0 = check_simulation(plant_hand, controller, plan, options, plant)
    nv = plant_hand.nv
    rng = np.random.default_rng(options.seed)
    run = _sampled if options.control == "sampled" else _radau if options.method == "scipy-radau" else _continuous
    started = time.perf_counter()
    reference = ReferenceTable(plan, t0, t0 + options.duration, options.reference_spacing, nv=nv) \
        if options.control == "continuous" else plan
    # Off in the numerical core: every non-finite value it meets is detected and reported with its context.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        log, steps, fault = run(plant_hand, controller, reference, options, plant, q0, v0, rng, t0, progress)
    wall = time.perf_counter() - started
    meta = {"integrator": (ars.NAME if options.method == "imex" else _RADAU_NAME) if options.control == "continuous"
            else f"sampled control at {options.rate:g} Hz (zero-order hold), plant RK4", "method": options.method,
            "dt": options.dt if options.control == "sampled" else None, "tolerance": options.tolerance,
            "duration": options.duration, "control": options.control, "rate": options.rate,
            "seed": options.seed, "steps": steps, "wall_time_s": wall, "controller": controller.name,
            **(metadata or {})}
    meta.update(log.metadata)
    true_state = meta.pop("true_state", None)
    arrays = log.arrays()
    tau_peak = np.abs(arrays["tau"]).max(axis=0) if arrays["t"].size else None
    if log.tau_peak is not None:  # the steps' peak, where the log holds the output grid already
        tau_peak = log.tau_peak if tau_peak is None else np.maximum(tau_peak, log.tau_peak)
    if options.control == "continuous" and not log.on_grid:
        arrays = resample(arrays, options.output_rate)
    result = SimulationResult.from_arrays(arrays, reference, plant_hand, controller, meta, true_state=true_state,
                                          tau_peak=tau_peak)
    if fault is not None:
        message, t_fault, joint = fault
        raise SimulationError(message, time=t_fault, joint=joint, partial=result)
    return result


def check_simulation(plant_hand: Hand, controller: Controller, plan: JointReference,
                     options: SimulationOptions = SimulationOptions(),
                     plant_options: PlantOptions = _DEFAULT_PLANT, *,
                     plant: PlantOptions | None = None) -> tuple[float, np.ndarray, np.ndarray]:
    """Every check :func:`simulate` makes before it starts (arguments, sizes, initial state, memory budgets).

    `plant` is the deprecated name of `plant_options` (as in :func:`simulate`).

    Returns:
        (t0, q0, v0): the plan's start time, s, and the initial state, (nv,) rad and rad/s.

    Raises:
        ConfigError, InputError: As :func:`simulate`, without simulating.
    """
    expect_type("plant_hand", plant_hand, Hand, "a prosthand.Hand (the plant, e.g. prosthand.load_hand())")
    expect_type("controller", controller, Controller, "a prosthand.control.Controller")
    expect_type("options", options, SimulationOptions, "a SimulationOptions")
    plant = _plant_options(plant_options, plant, "check_simulation", stacklevel=4)
    expect_type("plant_options", plant, PlantOptions, "a PlantOptions")
    if options.method == "scipy-radau" and options.control == "continuous" and (plant.noise_q or plant.noise_v):
        raise ConfigError("simulation.method", "'scipy-radau' integrates a smooth closed loop: it takes no "
                          f"measurement noise (plant.noise_q = {plant.noise_q:g}, noise_v = {plant.noise_v:g}); use "
                          "'imex'", options.method)
    if options.method == "scipy-radau" and options.control == "continuous":
        try:
            import scipy.integrate  # noqa: F401  (a dependency, imported only here: a broken install is one line)
        except ImportError:
            raise ConfigError("simulation.method", "'scipy-radau' needs scipy, which is not installed (pip install "
                              "scipy); the default 'imex' needs nothing more", options.method) from None
    nv = plant_hand.nv
    if controller.nv != nv:
        raise ConfigError("controller", f"controls {controller.nv} joints, the plant has {nv}")
    t0 = _start_time(plan)
    q0, v0 = _initial("q0", options.q0, nv), _initial("v0", options.v0, nv)
    ns = checked_initial_state(controller).size
    _check_memory(options, nv, ns, noisy=plant.noise_q > 0 or plant.noise_v > 0)
    return t0, q0, v0


def _plant_options(plant_options, plant, where: str, stacklevel: int = 4):
    """`plant_options`, or the deprecated keyword `plant` (with a DeprecationWarning)."""
    if plant is None:
        return plant_options
    if plant_options is not _DEFAULT_PLANT:
        raise InputError("plant", f"{where}() got both plant_options and the deprecated plant; give plant_options")
    warn_renamed("plant", "plant_options", f"{where}()", stacklevel=stacklevel)
    return plant


def _start_time(plan) -> float:
    """The plan's t0, s, after checking that `plan` is one (sample, t0, tf) and starts at a sane time."""
    if not all(hasattr(plan, name) for name in ("sample", "t0", "tf")):
        raise InputError("plan", "expected a joint plan with sample(t), t0 and tf (e.g. "
                         f"prosthand.planning.paper_plan(hand)), got {type(plan).__name__}", plan)
    t0 = plan.t0
    if isinstance(t0, bool) or not isinstance(t0, (int, float, np.integer, np.floating)) \
            or not abs(float(t0)) <= MAX_DURATION:
        raise InputError("plan", f"t0 = {t0!r}; expected a finite start time within +-{MAX_DURATION:g} s", t0)
    return float(t0)


def _log_row_bytes(nv: int, ns: int) -> int:
    """Memory of one logged step: the row's objects, then its share of the stacked arrays."""
    return 512 + 16 * (1 + 3 * nv + ns)


def _check_memory(options: SimulationOptions, nv: int, ns: int, *, noisy: bool) -> None:
    """Each table the run allocates within MAX_ARRAY_BYTES (for `nv` joints and `ns` controller states)."""
    d = options.duration
    if options.control == "continuous":
        step_key = "fixed_step" if options.fixed_step else "max_step"
        step = options.fixed_step or options.max_step
        tables = [("output_rate", 8 * (d * options.output_rate + 2) * (1 + 5 * nv + ns), "the results"),
                  ("reference_spacing", 8 * (d / options.reference_spacing + 2) * 33 * nv, "the reference table"),
                  (step_key, (d / step + 1) * _log_row_bytes(nv, ns), "the log of its fewest steps")]
        if noisy:
            tables.append(("noise_rate", 8 * (d * options.noise_rate + 2) * 2 * nv, "the noise grid"))
    else:  # per control period: the reference, the log and the results
        tables = [("rate", (d * options.rate + 1) * (8 * (3 * nv + 5 * nv + ns) + _log_row_bytes(nv, ns)),
                   "the log and results of its control periods")]
    for key, size, what in tables:
        if size > MAX_ARRAY_BYTES:
            value = getattr(options, key)
            raise ConfigError(f"simulation.{key}", f"{value:g} makes {what} about {size / 2**30:.3g} GiB over "
                              f"{d:g} s with {nv} joints and {ns} controller states; more than "
                              f"{MAX_ARRAY_BYTES / 2**30:g} GiB are refused", value)


def _magnitudes(label: str, names: list[str], values: np.ndarray, unit: str, k: int) -> str:
    return f"{label}[{names[k]}] = {values[k]:.4g} {unit}"


def _law_fault(tau: np.ndarray, accel: np.ndarray, t: float, names: list[str], q: np.ndarray, v: np.ndarray,
               ref: tuple[np.ndarray, np.ndarray, np.ndarray], state: np.ndarray, when: str = "at"):
    """None, or (message, time, joint) when the law's torque or the plant's acceleration is non-finite.

    The message gives what the law was evaluated at (the joint's measured state and reference, and the
    largest |entry| of the law's state), so that the value that caused it can be found."""
    if np.isfinite(tau).all() and np.isfinite(accel).all():
        return None
    bad_tau = ~np.isfinite(tau)  # a bad torque is the cause; the accelerations of its digit follow
    k = int(np.flatnonzero(bad_tau if bad_tau.any() else ~np.isfinite(accel))[0])
    what = "torque from the controller" if bad_tau.any() else "acceleration of the plant"
    context = ", ".join([_magnitudes("tau", names, tau, "N m", k), _magnitudes("q", names, q, "rad", k),
                         _magnitudes("v", names, v, "rad/s", k),
                         _magnitudes("q_desired", names, ref[0], "rad", k),
                         _magnitudes("q_dot_desired", names, ref[1], "rad/s", k),
                         _magnitudes("q_ddot_desired", names, ref[2], "rad/s^2", k)])
    if state.size:
        context += f", max |controller state| = {np.abs(state).max():.4g}"
    return f"non-finite {what} {when} t = {t:.6g} s, joint '{names[k]}' ({context})", t, names[k]


def _jacobian_fault(matrices: list[np.ndarray], t: float, names: list[str]):
    """None, or (message, time, joint) when a torque Jacobian of the law has a non-finite entry."""
    for m in matrices:
        bad = ~np.isfinite(m)
        if bad.any():
            i, k = (int(x) for x in np.argwhere(bad)[0])
            return (f"non-finite torque Jacobian from the controller at t = {t:.6g} s: d tau[{names[i]}] / "
                    f"d {names[k]} = {m[i, k]} (the law is not finite next to this state)", t, names[i])
    return None


def _check(q: np.ndarray, v: np.ndarray, t: float, names: list[str], max_speed: float, tau: np.ndarray):
    """None, or (message, time, joint) when the state is non-finite or blows up (`tau`: the torque
    applied over the step, N m, for the message)."""
    if np.abs(v).max() < max_speed and np.isfinite(q).all():  # NaN compares False: caught here too
        return None
    bad = ~np.isfinite(q) | ~np.isfinite(v)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        return (f"non-finite state at t = {t:.6g} s, joint '{names[k]}' (q = {q[k]}, v = {v[k]}, after the torque "
                f"tau[{names[k]}] = {tau[k]:.4g} N m, largest |tau| {np.abs(tau).max():.4g} N m)", t, names[k])
    k = int(np.argmax(np.abs(v)))
    return (f"blow-up at t = {t:.6g} s: joint '{names[k]}' at {v[k]:.4g} rad/s exceeds "
            f"{max_speed:g} rad/s (reduce the step or the gains)", t, names[k])


def _smooth_noise(samples: np.ndarray, t0: float, period: float) -> Callable[[float], tuple[np.ndarray, np.ndarray]]:
    """Measurement noise n(t) = (n_q, n_v), each (nv,), from samples (cells, 2 nv) drawn every `period` s from t0,
    interpolated by C1 cubic Hermite with Catmull-Rom slopes: smooth, band-limited to about the sampling
    rate's half, and equal to the samples on the grid. Held piecewise constant, its jumps forced the
    integrator to stop at every cell (about 20 000 steps on the paper's 20 s at 1 kHz); smooth, the steps
    follow the closed loop."""
    cells, nv = samples.shape[0], samples.shape[1] // 2
    slopes = np.gradient(samples, axis=0) if cells > 1 else np.zeros_like(samples)

    def noise_at(t: float) -> tuple[np.ndarray, np.ndarray]:
        x = (t - t0) / period
        i = min(max(int(x), 0), cells - 2) if cells > 1 else 0
        if cells == 1:
            n = samples[0]
        else:
            u = min(max(x - i, 0.0), 1.0)
            u2, u3 = u * u, u * u * u
            n = ((2 * u3 - 3 * u2 + 1) * samples[i] + (u3 - 2 * u2 + u) * slopes[i]
                 + (3 * u2 - 2 * u3) * samples[i + 1] + (u3 - u2) * slopes[i + 1])
        return n[:nv], n[nv:]

    return noise_at


def _continuous(hand: Hand, controller: Controller, ref: ReferenceTable, options, plant, q, v, rng, t0, progress):
    model, data = hand.model, hand.model.createData()
    nv, t_end = hand.nv, t0 + options.duration
    g, d = ars.GAMMA, ars.DELTA
    dist = plant.disturbance.function(nv)
    limit = hand.effort if plant.torque_limit else None
    eye, names = np.eye(nv), hand.joint_names
    noisy = plant.noise_q > 0 or plant.noise_v > 0
    if noisy:  # drawn on a fixed grid, interpolated smoothly in between: independent of the step sizes
        period = 1.0 / options.noise_rate
        cells = int(math.ceil(options.duration / period)) + 1
        noise_q = plant.noise_q * rng.standard_normal((cells, nv))
        noise_v = plant.noise_v * rng.standard_normal((cells, nv))
        noise_at = _smooth_noise(np.hstack([noise_q, noise_v]), t0, period)
    atol_q, atol_v = options.tolerance, options.tolerance / options.velocity_scale
    rtol_v = options.velocity_rtol
    max_speed2 = options.max_speed ** 2

    def plant_accel(t, q, v, tau):
        if limit is not None:
            tau = np.clip(tau, -limit, limit)
        return pin.aba(model, data, q, v, tau if dist is None else tau + dist(np.array([t]))[0]), tau

    def linearize(mode):
        """controller.linearize at this step's start (qm, vm, ref1, s), asking for `mode`'s Jacobians."""
        out = controller.linearize(t, qm, vm, *ref1, s, torque_jacobian=mode)
        if mode and out[2].Tv is None:  # a law written for a boolean torque_jacobian: ask for both
            out = controller.linearize(t, qm, vm, *ref1, s, torque_jacobian=True)
            if out[2].Tv is None:
                raise ConfigError("controller", f"{type(controller).__name__}.linearize(torque_jacobian=True) "
                                  "returned no Tv (expected the (nv, nv) torque Jacobian in q_dot)")
        return out

    s = controller.initial_state()
    log = _Log(nv, s.size)
    max_steps = min(MAX_STEPS, MAX_ARRAY_BYTES // _log_row_bytes(nv, s.size))
    fixed = options.fixed_step
    t, h, steps, rejected = t0, fixed or options.initial_step, 0, 0
    jac_age, pos_age = options.jacobian_every, options.position_jacobian_every  # steps since Tv, Tq
    next_report, lower = 0.01, np.tril_indices(nv, -1)
    n_q = n_v = 0.0
    while True:
        # Stage 1 at t: the law, the plant's acceleration and the frozen matrices of this step.
        if noisy:
            n_q, n_v = noise_at(t)
        ref1 = ref(t)
        qm, vm = (q + n_q, v + n_v) if noisy else (q, v)  # what the controller measures
        tau, s_dot1, lin = linearize(True if pos_age >= options.position_jacobian_every else
                                     "velocity" if jac_age >= options.jacobian_every else False)
        if lin.Tv is not None:
            Tv, jac_age = lin.Tv, 0
        if lin.Tq is not None:
            Tq, pos_age = lin.Tq, 0
        a1, applied = plant_accel(t, q, v, tau)
        fresh = [m for m in (lin.Tq, lin.Tv) if m is not None]  # new Jacobians: they enter the stage solve
        if not math.isfinite(tau @ tau + a1 @ a1 + sum(float(m.sum()) for m in fresh)):  # cheap test first
            fault = _law_fault(tau, a1, t, names, qm, vm, ref1, s) or _jacobian_fault(fresh, t, names)
            if fault is not None:
                return log, steps, fault
        log.add(t, q, v, applied, s)
        if t >= t_end - 1e-12:
            break
        m_inv = pin.computeMinverse(model, data, q)  # upper triangle only
        m_inv[lower] = m_inv.T[lower]
        Ts, keep = lin.Ts, None
        if limit is not None and np.any(saturated := np.abs(tau) >= limit):
            # a saturated joint's torque no longer depends on the state: neither may its linear part
            keep = (~saturated).astype(float)[:, None]
            Tq, Tv, Ts = Tq * keep, Tv * keep, Ts * keep
            jac_age, pos_age = options.jacobian_every, options.position_jacobian_every  # fresh once it ends
        Bq, Bv, Bs, Sq, Sv = m_inv @ Tq, m_inv @ Tv, m_inv @ Ts, lin.Sq, lin.Sv
        BSq, BSv = Bs @ Sq, Bs @ Sv  # the state's coupling folded into (nv, nv) matrices once per step
        # The implicit part is the law's linearisation about this step's start (t, q, v, s) in the
        # tracking-error coordinates: f_I = J (x - x_n - (x_d(t') - x_d(t))), the feedback moving with
        # the reference x_d = (q_desired, q_dot_desired), to first order f_I = J (x - x_n) + F (t' - t) with
        # F = -J x_d'(t) (any F keeps the split f_E + f_I = f exact). Left explicit, the reference's
        # motion is a stiff forcing that lags the stages: the state sat off the slow manifold by O(h)
        # (a plant acceleration of tens of rad/s^2 where the motion has ~1), which bounded the step
        # (half the steps, the same deviation from converged runs). f_I acts on deviations only, so
        # the large, balanced feedback terms never pass through the frozen M^-1, and at the step's
        # start f_E is the whole right-hand side.
        fe1, se1 = a1, s_dot1
        Bs_se1 = Bs @ se1
        last_bad = None
        while True:  # attempt a step of size h (retried smaller on rejection)
            h = min(h, t_end - t)
            hg = h * g
            Fv, Fs = -(Bq @ ref1[1] + Bv @ ref1[2]), -(Sq @ ref1[1] + Sv @ ref1[2])  # (Bv may be fresh)
            K = Bq + hg * BSq  # with s eliminated: dv = solve (dv* + hg (K dq0 + Bs ds* + c G))
            G = Fv + hg * (Bs @ Fs)
            solve = np.linalg.inv(eye - hg * (Bv + hg * (BSv + K)))

            def implicit(dq_star, dv_star, ds_star, Bs_ds_star, elapsed):
                """The stage x_i = x_n + d_star + hg f_I(x_i, t + elapsed), given d_star = x_star - x_n
                (and Bs ds_star): its deviations (dq, dv, ds) from the step's start and the implicit
                rates of v and s."""
                dq0 = dq_star + hg * v
                dv = solve @ (dv_star + hg * (K @ dq0 + Bs_ds_star + elapsed * G))
                dq = dq0 + hg * dv
                si = Sq @ dq + Sv @ dv + elapsed * Fs
                return dq, dv, ds_star + hg * si, (dv - dv_star) / hg, si

            # Stage 2 (time t + g h)
            dq2, dv2, ds2, fi2, si2 = implicit(0.0, hg * fe1, hg * se1, hg * Bs_se1, hg)
            q2, v2, s2 = q + dq2, v + dv2, s + ds2
            if noisy:
                n_q2, n_v2 = noise_at(t + hg)
            tau2, s_dot2 = controller.output(t + hg, *((q2 + n_q2, v2 + n_v2) if noisy else (q2, v2)), *ref(t + hg),
                                             s2)
            if not math.isfinite(tau2 @ tau2) and not np.isfinite(tau2).all():  # for the report if the steps
                qm2, vm2 = (q2 + n_q2, v2 + n_v2) if noisy else (q2, v2)  # underflow
                last_bad = _law_fault(tau2, np.zeros(nv), t, names, qm2, vm2, ref(t + hg), s2, "just after")
            a2, _ = plant_accel(t + hg, q2, v2, tau2)
            fe2, se2 = a2 - fi2, s_dot2 - si2  # f_E = f - f_I at stage 2
            # Stage 3 (time t + h): the step's result
            c1, c2, c3 = h * d, h * (1.0 - d), h * (1.0 - g)
            ds_star = c1 * se1 + c2 * se2 + c3 * si2
            dq3, dv3, ds3, fi3, si3 = implicit(c3 * v2, c1 * fe1 + c2 * fe2 + c3 * fi2, ds_star, Bs @ ds_star, h)
            v3 = v + dv3
            # Embedded IMEX Euler (explicit at t, implicit at t + h): an O(h^2) local error estimate.
            # The velocity part is filtered twice through the stage solve (Shampine's device, as
            # RADAU5 does after a rejection): its stiff components, which the L-stable implicit part
            # damps (the fast modes, |lambda| ~ 1e4 1/s), do not shrink the step. Measured on the
            # paper's scenario: 1-2 % fewer steps than one filter at the same deviation from converged
            # runs (with the reference's motion left explicit it had halved the base-parameter
            # deviation). The estimate's error enters as the velocity change it causes.
            dv_err = dv3 - h * (fe1 + fi3)
            ds_err = ds3 - h * (se1 + si3)
            err = max(np.abs(dq3 - h * v3).max() / atol_q,
                      (np.abs(solve @ (solve @ (dv_err + h * (Bs @ ds_err))))
                       / (atol_v + rtol_v * np.maximum(np.abs(v), np.abs(v3)))).max())
            if not err < 1e10:  # NaN included
                err = 1e10
            factor = min(options.max_growth, max(0.2, 0.9 / math.sqrt(max(err, 1e-10))))
            if err <= 1.0 or fixed:
                break
            rejected += 1
            h *= factor
            if h < MIN_STEP or t + h == t:  # the second: steps below the time's resolution
                if last_bad is not None:
                    return log, steps, last_bad
                worst = names[int(np.argmax(np.abs(dv_err)))]
                return log, steps, (f"step size underflow at t = {t:.6g} s, worst at joint '{worst}' (the "
                                    "closed loop is not integrable at this tolerance)", t, worst)
            if jac_age > 0:  # a stale (stiff) Jacobian in q_dot may be the cause: refresh it for the retry
                Tv, jac_age = linearize("velocity")[2].Tv, 0
                if keep is not None:
                    Tv = Tv * keep
                Bv = m_inv @ Tv
        t, q, v, s = t + h, q + dq3, v3, s + ds3
        steps += 1
        if steps > max_steps:
            return log, steps, (f"more than {max_steps} steps by t = {t:.6g} s (the step log's budget of "
                                f"{MAX_ARRAY_BYTES / 2**30:g} GiB, or MAX_STEPS): the loop needs smaller steps than "
                                "simulation.tolerance and max_step allow over this duration; raise the tolerance "
                                "or shorten the run", t, None)
        jac_age += 1
        pos_age += 1
        h = fixed or min(h * factor, options.max_step)
        if not (v @ v < max_speed2 and math.isfinite(q @ q)):  # sufficient for max|v| < max_speed
            fault = _check(q, v, t, names, options.max_speed, applied)
            if fault is not None:
                return log, steps, fault
        if progress is not None and (t - t0) / options.duration >= next_report:
            progress((t - t0) / options.duration)
            next_report += 0.01
    log.metadata = {"rejected_steps": rejected}
    return log, steps, None


_RADAU_NAME = (f"scipy.integrate Radau IIA (order 5), rtol {RADAU_RTOL:g}, atol {RADAU_ATOL:g}, on ClosedLoop with "
               "its Jacobian (Pinocchio's ABA derivatives and the law's), sparse LU")


def _radau(hand: Hand, controller: Controller, ref: ReferenceTable, options, plant, q, v, rng, t0, progress):
    """Continuous control by scipy's Radau on :class:`ClosedLoop`, step by step (``scipy.integrate.Radau``,
    what ``solve_ivp(method="Radau")`` drives): the log holds the output grid (each step's dense output),
    its ``tau_peak`` the peak over the accepted steps; progress, the speed check and the step budget after
    each step, as in :func:`_continuous`.

    The Jacobian is handed over as a sparse matrix (the digits decouple: 1.5 % of it is non-zero), so
    that scipy factorises it by SuperLU: its dense LU goes through OpenBLAS, whose threads made a run 6 to
    15 times slower on a loaded 2-core machine (the 168 x 168 iteration matrix of the paper's scenario)."""
    from scipy.integrate import Radau
    from scipy.sparse import csc_matrix

    loop = ClosedLoop(hand, controller, ref, plant)
    nv, t_end, names = hand.nv, t0 + options.duration, hand.joint_names
    x0 = loop.x0(q, v)
    log = _Log(nv, x0.size - 2 * nv)
    log.on_grid = True
    max_steps = min(MAX_STEPS, MAX_ARRAY_BYTES // _log_row_bytes(nv, x0.size - 2 * nv))
    n = int(math.floor(options.duration * options.output_rate + 1e-9))
    grid = t0 + np.arange(n + 1) / options.output_rate
    if grid[-1] < t_end - 1e-12:
        grid = np.append(grid, t_end)
    solver = Radau(loop.rhs, t0, x0, t_end, jac=lambda t, x: csc_matrix(loop.jacobian(t, x)), rtol=RADAU_RTOL,
                   atol=RADAU_ATOL, first_step=min(options.initial_step, options.duration), max_step=options.max_step)
    log.add(t0, x0[:nv], x0[nv:2 * nv], loop.torque(t0, x0), x0[2 * nv:])
    peak, k, steps, next_report, fault = np.abs(log.rows[0][3]), 1, 0, 0.01, None
    while solver.status == "running":
        message = solver.step()
        if solver.status == "failed":
            fault = (f"scipy's Radau stopped at t = {solver.t:.6g} s: {message}", solver.t, None)
            break
        steps += 1
        t, x = solver.t, solver.y
        peak = np.maximum(peak, np.abs(loop.torque(t, x)))
        j = k + int(np.searchsorted(grid[k:], t, side="right"))
        if j > k:
            dense = solver.dense_output()
            for tk, xk in zip(grid[k:j], dense(grid[k:j]).T):
                log.add(tk, xk[:nv], xk[nv:2 * nv], loop.torque(tk, xk), xk[2 * nv:])
            k = j
        fault = _check(x[:nv], x[nv:2 * nv], t, names, options.max_speed, loop.torque(t, x))
        if fault is None and steps > max_steps:
            fault = (f"more than {max_steps} steps by t = {t:.6g} s (the step log's budget, or MAX_STEPS): "
                     "scipy's Radau needs smaller steps than its tolerances allow over this duration", t, None)
        if fault is not None:
            break
        if progress is not None and (t - t0) / options.duration >= next_report:
            progress(min(1.0, (t - t0) / options.duration))
            next_report = math.floor((t - t0) / options.duration * 100 + 1e-9) / 100 + 0.01
    if fault is not None and solver.t > log.rows[-1][0]:  # a partial run ends at its last step, as imex's
        log.add(solver.t, solver.y[:nv], solver.y[nv:2 * nv], loop.torque(solver.t, solver.y), solver.y[2 * nv:])
    log.tau_peak = peak
    log.metadata = {"rhs_evaluations": int(solver.nfev), "jacobians": int(solver.njev),
                    "lu_decompositions": int(solver.nlu), "tolerance": None, "rtol": RADAU_RTOL,
                    "atol": RADAU_ATOL}  # simulation.tolerance is imex's
    return log, steps, fault


def _sampled(hand: Hand, controller: Controller, plan, options, plant, q, v, rng, t0, progress):
    model, data = hand.model, hand.model.createData()
    nv, period = hand.nv, 1.0 / options.rate
    n_samples = max(1, int(round(options.duration / period)))
    sub = max(1, int(math.ceil(period / options.dt)))
    h = period / sub
    t_k = t0 + period * np.arange(n_samples + 1)
    ref = sample_checked(plan, t_k, nv)
    dist = plant.disturbance.function(nv)
    limit = hand.effort if plant.torque_limit else None
    names = hand.joint_names
    s = controller.initial_state()
    log = _Log(nv, s.size)
    every = max(1, n_samples // 100)
    warned = False
    for k in range(n_samples + 1):
        if not warned and k % _STABILITY_EVERY == 0 and k < n_samples:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                sampled_stability(hand, controller, options.rate, q, v, tuple(r[k] for r in ref), s, t=t_k[k],
                                  when="at the start" if k == 0 else f"at t = {t_k[k]:.3g} s")
            for w in caught:
                warnings.warn(w.message, stacklevel=4)
            warned = bool(caught)
        qm = q + plant.noise_q * rng.standard_normal(nv) if plant.noise_q > 0 else q
        vm = v + plant.noise_v * rng.standard_normal(nv) if plant.noise_v > 0 else v
        tau, s_dot = controller.output(t_k[k], qm, vm, ref[0][k], ref[1][k], ref[2][k], s)
        fault = _law_fault(tau, np.zeros(nv), t_k[k], names, qm, vm, tuple(r[k] for r in ref), s)
        if fault is not None:
            return log, k, fault
        if limit is not None:
            tau = np.clip(tau, -limit, limit)
        log.add(t_k[k], q, v, tau, s)
        if k == n_samples:
            break
        s = s + period * s_dot
        for j in range(sub):  # RK4 on the plant with the torque held
            t = t_k[k] + j * h
            u0, u_mid, u1 = (tau,) * 3 if dist is None else tuple(tau + dist(np.array([t, t + h / 2, t + h])))
            k1v = pin.aba(model, data, q, v, u0)
            k2v = pin.aba(model, data, q + 0.5 * h * v, v + 0.5 * h * k1v, u_mid)
            k3v = pin.aba(model, data, q + 0.5 * h * (v + 0.5 * h * k1v), v + 0.5 * h * k2v, u_mid)
            k4v = pin.aba(model, data, q + h * (v + 0.5 * h * k2v), v + h * k3v, u1)
            q = q + h / 6 * (v + 2 * (v + 0.5 * h * k1v) + 2 * (v + 0.5 * h * k2v) + (v + h * k3v))
            v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        fault = _check(q, v, t_k[k + 1], names, options.max_speed, tau)
        if fault is not None:
            return log, k + 1, fault
        if progress is not None and (k + 1) % every == 0:
            progress((k + 1) / n_samples)
    return log, n_samples, None


def _sampled_radius(m_inv: np.ndarray, Tq: np.ndarray, Tv: np.ndarray, rate: float) -> float:
    """Spectral radius of tau = Tq q + Tv v held over T = 1/rate on q_ddot = M^-1 tau (zero-order hold)."""
    T, n = 1.0 / rate, m_inv.shape[0]
    a = np.block([[np.eye(n) + 0.5 * T * T * (m_inv @ Tq), T * np.eye(n) + 0.5 * T * T * (m_inv @ Tv)],
                  [T * (m_inv @ Tq), np.eye(n) + T * (m_inv @ Tv)]])
    return float(np.max(np.abs(np.linalg.eigvals(a))))


def sampled_stability(hand: Hand, controller: Controller, rate: float, q: np.ndarray, v: np.ndarray,
                      reference: tuple[np.ndarray, np.ndarray, np.ndarray], state: np.ndarray, *,
                      warn: bool = True, when: str = "at the start", t: float = 0.0) -> float:
    """Spectral radius of the sampled feedback loop at `rate` (Hz), linearised at one state.

    The law's own linear part (``Controller.linearize``: for the adaptive law the
    finite-difference torque Jacobian, which includes the estimate's velocity feedback
    Lambda M_hat) held over T = 1/rate on the plant q_ddot = M^-1 tau gives
    x_{k+1} = A x_k; a radius >= 1 is unstable. The simulator checks at the start and
    again during the run, because the adaptive law's estimate makes it stiffer.
    Warns (:class:`SampledControlWarning`, once per call) when the radius is >= 1,
    with the rate the loop needs.

    Args:
        q, v: (nv,) state, rad and rad/s. reference: q_desired, q_dot_desired, q_ddot_desired, each (nv,).
        state: The law's internal state. when: Text for the warning ("at t = 1.2 s").
        t: The time passed to the law, s.

    Returns:
        The spectral radius (``inf``, without a warning, when the law's linear part is not finite there).
    """
    expect_type("hand", hand, Hand, "a prosthand.Hand")
    expect_type("controller", controller, Controller, "a prosthand.control.Controller")
    _, _, lin = controller.linearize(t, q, v, *reference, state)
    if not (np.isfinite(lin.Tq).all() and np.isfinite(lin.Tv).all()):
        return math.inf  # no eigenvalues of that; the run reports the law's non-finite torque next
    m_inv = np.linalg.inv(hand.mass_matrix(q))
    radius = _sampled_radius(m_inv, lin.Tq, lin.Tv, rate)
    if warn and radius >= 1.0:
        low, high = rate, rate
        while high < 1e8 and _sampled_radius(m_inv, lin.Tq, lin.Tv, high) >= 1.0:
            low, high = high, 2.0 * high
        for _ in range(30):  # bisect the stability boundary
            mid = 0.5 * (low + high)
            low, high = (mid, high) if _sampled_radius(m_inv, lin.Tq, lin.Tv, mid) >= 1.0 else (low, mid)
        warnings.warn(SampledControlWarning(
            f"the {controller.name} gains are unstable sampled at {rate:g} Hz {when} (spectral radius "
            f"{radius:.3g} >= 1): expect divergence; the loop needs a rate above about {high:.0f} Hz "
            "(or lower gains)"), stacklevel=3)
    return radius
