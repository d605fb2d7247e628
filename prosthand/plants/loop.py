"""Sampled control of any :class:`~prosthand.plants.base.Plant`: the controller at a fixed rate, torque held.

At each control instant t_k = t0 + k / rate the loop reads the plant's joint state, lets an
optional observer act (``observe(k, t)``: log the object, set the controller's binary contact
flags, release a support), evaluates ``controller.output(t, q, v, q_desired, q_dot_desired,
q_ddot_desired, state)``, holds the torque over the period while the plant integrates at its
own step, and updates the controller's state by forward Euler (as the sampled path of
:func:`prosthand.simulation.simulate` does). Every plant runs the same controllers and gives
the same :class:`~prosthand.simulation.SimulationResult`.

A non-finite torque or state, a joint faster than ``max_speed``, or a fault the plant reports
(``Plant.fault``: a penetration blow-up, a failed contact solve) stops the run with a
:class:`~prosthand.errors.SimulationError` naming the time and the joint or digit; its
``partial`` holds the result so far.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from .._reading import expect_type
from ..control import Controller
from ..errors import ConfigError, InputError, SimulationError
from ..simulation import SimulationResult
from .base import Plant

__all__ = ["run_sampled", "simulate_plant", "MAX_PERIODS"]

MAX_PERIODS = 2_000_000
"""Most control periods of one run (about 8 minutes simulated at 4 kHz)."""


def _check(plant: Plant, controller: Controller, duration: float, rate: float, output_rate: float) -> int:
    expect_type("plant", plant, Plant, "a prosthand.plants.Plant (FreeMotionPlant or MujocoPlant)")
    expect_type("controller", controller, Controller, "a prosthand.control.Controller")
    if controller.nv != plant.nv:
        raise ConfigError("controller", f"controls {controller.nv} joints, the plant has {plant.nv}")
    for key, value in (("duration", duration), ("rate", rate), ("output_rate", output_rate)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise ConfigError(f"simulation.{key}", f"expected a positive number, got {value!r}", value)
    periods = duration * rate
    if abs(periods - round(periods)) > 1e-9 * max(1.0, periods) or round(periods) < 1:
        raise ConfigError("simulation.duration", f"{duration:g} s is not a whole number of control periods at "
                          f"{rate:g} Hz", duration)
    if periods > MAX_PERIODS:
        raise ConfigError("simulation.duration", f"{duration:g} s at {rate:g} Hz is {periods:.3g} control periods; "
                          f"more than {MAX_PERIODS} are refused", duration)
    ratio = (1.0 / rate) / plant.timestep
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise ConfigError("simulation.rate", f"the control period 1/{rate:g} s is not a whole number of the plant's "
                          f"{plant.timestep:g} s steps", rate)
    return int(round(periods))


def run_sampled(plant: Plant, controller: Controller, plan, *, duration: float, rate: float = 4000.0,
                q0=None, v0=None, observe: Callable[[int, float], None] | None = None,
                progress: Callable[[float], None] | None = None, output_rate: float = 500.0,
                max_speed: float = 1e4, metadata: dict | None = None) -> SimulationResult:
    """Run `controller` on `plant` tracking `plan` for `duration` s with sampled control at `rate` Hz.

    Args:
        plant: Any :class:`Plant` (reset here to q0, v0).
        controller: Any :class:`~prosthand.control.Controller`.
        plan: The joint reference (``sample(t) -> q_desired, q_dot_desired, q_ddot_desired``, each (N, nv); t0).
        duration: Simulated time, s, a whole number of control periods.
        rate: Control rate, Hz; the period must be a whole number of plant steps.
        q0, v0: (nv,) initial state, rad and rad/s (default the plan's start, at rest).
        observe: Called as ``observe(k, t)`` at every control instant, before the controller.
        progress: Called with the completed fraction (0..1) about a hundred times.
        output_rate: The result keeps the control instants on this grid (Hz, at most `rate`); the peak torque
            (``tau_peak``) is over every control instant.
        max_speed: A joint faster than this (rad/s) is a blow-up.
        metadata: Extra JSON-able entries stored with the result.

    Returns:
        The :class:`~prosthand.simulation.SimulationResult` (``metadata["plant"]`` names the plant).

    Raises:
        SimulationError: A fault (see the module docstring); ``partial`` holds the run so far.
        ConfigError, InputError: Wrong arguments.
    """
    n = _check(plant, controller, duration, rate, output_rate)
    t0 = float(plan.t0)
    period, nv = 1.0 / rate, plant.nv
    times = t0 + period * np.arange(n + 1)
    ref = [np.asarray(r) for r in plan.sample(times)]
    if ref[0].shape != (n + 1, nv) or not all(np.isfinite(r).all() for r in ref):
        raise InputError("plan", f"expected finite references of shape ({n + 1}, {nv})", plan)
    from .._arrays import vector

    q0 = ref[0][0] if q0 is None else vector("q0", q0, nv)
    v0 = np.zeros(nv) if v0 is None else vector("v0", v0, nv)
    plant.reset(q0, v0)
    q, v = plant.q, plant.v
    s = controller.initial_state()
    keep = max(1, int(round(rate / min(output_rate, rate))))
    rows: list[tuple] = []
    tau_peak = np.zeros(nv)
    names, every = plant.joint_names, max(1, n // 100)
    started = time.perf_counter()
    fault = None
    for k in range(n + 1):
        t = times[k]
        if observe is not None:
            observe(k, t)
            q, v = plant.q, plant.v  # the observer may have changed the plant (a support released)
        tau, s_dot = controller.output(t, q, v, ref[0][k], ref[1][k], ref[2][k], s)
        if not math.isfinite(tau @ tau + s_dot @ s_dot):
            j = int(np.flatnonzero(~np.isfinite(tau))[0]) if not np.isfinite(tau).all() else None
            fault = (f"non-finite {'torque' if j is not None else 'state derivative'} from the {controller.name} "
                     f"controller at t = {t:.6g} s" + (f", joint '{names[j]}'" if j is not None else ""), t,
                     None if j is None else names[j])
            break
        np.maximum(tau_peak, np.abs(tau), out=tau_peak)
        if k % keep == 0 or k == n:
            rows.append((t, q, v, tau, s.copy()))
        if k == n:
            break
        s = s + period * s_dot
        plant.step(tau, period)
        q, v = plant.q, plant.v
        fault = _plant_fault(plant, q, v, times[k + 1], names, max_speed)
        if fault is not None:
            break
        if progress is not None and (k + 1) % every == 0:
            progress((k + 1) / n)
    wall = time.perf_counter() - started
    meta = {"plant": plant.name, "integrator": f"sampled control at {rate:g} Hz (zero-order hold), "
            f"plant step {plant.timestep:g} s", "dt": plant.timestep, "control": "sampled", "rate": rate,
            "duration": duration, "steps": k, "wall_time_s": wall, "controller": controller.name, **(metadata or {})}
    arrays = _arrays(rows, nv, controller.initial_state().size)
    result = SimulationResult.from_arrays(arrays, plan, plant.hand, controller, meta, tau_peak=tau_peak)
    if fault is not None:
        message, t_fault, where = fault
        raise SimulationError(message, time=t_fault, joint=where, partial=result)
    return result


def _plant_fault(plant: Plant, q: np.ndarray, v: np.ndarray, t: float, names: list[str], max_speed: float):
    """None, or (message, time, joint or digit) after a step to the state (q, v)."""
    speed2 = v @ v
    if speed2 < max_speed * max_speed and math.isfinite(q @ q):  # the cheap test first (NaN fails it)
        found = plant.fault()
        if found is None:
            return None
        what, where = found
        return f"{what} at t = {t:.6g} s" + (f" (digit '{where}')" if where else ""), t, where
    if not (np.isfinite(q).all() and np.isfinite(v).all()):
        j = int(np.flatnonzero(~(np.isfinite(q) & np.isfinite(v)))[0])
        return f"non-finite state at t = {t:.6g} s, joint '{names[j]}'", t, names[j]
    if np.abs(v).max() >= max_speed:
        j = int(np.argmax(np.abs(v)))
        return f"blow-up at t = {t:.6g} s: joint '{names[j]}' at {v[j]:.4g} rad/s exceeds {max_speed:g} rad/s", t, names[j]
    return None


def _arrays(rows: list[tuple], nv: int, ns: int) -> dict[str, np.ndarray]:
    if not rows:
        return {"t": np.zeros(0), **{key: np.zeros((0, nv)) for key in ("q", "v", "tau")}, "state": np.zeros((0, ns))}
    t, q, v, tau, s = (np.array(c) for c in zip(*rows))
    return {"t": t, "q": q, "v": v, "tau": tau, "state": s.reshape(len(rows), ns)}


def simulate_plant(plant: Plant, controller: Controller, plan, options, plant_options=None, *,
                   progress: Callable[[float], None] | None = None, metadata: dict | None = None) -> SimulationResult:
    """:func:`prosthand.simulation.simulate` on a :class:`Plant` object: :func:`run_sampled` with the options'
    duration, control rate, initial state, output rate and max speed (the plant integrates at its own
    ``timestep``: ``options.dt`` is not used).

    Raises:
        ConfigError: Continuous control (a plant object is stepped with the torque held), or plant options
            (noise, disturbance, torque limits) that a plant object does not take.
    """
    from ..simulation import PlantOptions

    if options.control != "sampled":
        raise ConfigError("simulation.control", "a plant object (prosthand.plants) runs with sampled control; "
                          "give SimulationOptions(control='sampled', rate=...)", options.control)
    if plant_options is not None and plant_options != PlantOptions():
        raise ConfigError("plant_options", "noise, disturbances and torque limits are options of the Pinocchio "
                          "plant (a Hand); a plant object takes none", plant_options)
    return run_sampled(plant, controller, plan, duration=options.duration, rate=options.rate, q0=options.q0,
                       v0=options.v0, progress=progress, output_rate=min(options.output_rate, options.rate),
                       max_speed=options.max_speed, metadata=metadata)
