"""The grasp scenario as a Python API: approach, squeeze, release the support, hold.

::

    from prosthand import load_hand
    from prosthand.contact import GraspConfig, run_grasp
    result = run_grasp(load_hand(), GraspConfig(object_mass=0.1, friction=0.6))
    result.held, result.slip_mm, result.summary()["contacts"]

The phases: over ``[0, approach_time]`` the paper's Figure 7 motion, its end moved so that each
pad ends on the rod's surface (:func:`~prosthand.contact.plan.grasp_plan`); the squeeze rises
over ``ramp_time`` once every pad touches; at ``release_time`` the rod's support (a weld) is
removed; the hand holds until ``duration``. The rod is *dropped* when its centre moves more than
``drop_distance`` from its pose at the release (its ``drop_time`` the first such instant); the
``slip`` is the largest displacement of its centre from that pose over the hold.
"""

from __future__ import annotations

import math
import time
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .._reading import expect_type
from ..control import AdaptiveController, Gains
from ..errors import ConfigError, InputError, SimulationError
from ..model import Hand, load_hand
from ..plants import MujocoPlant, Rod, run_sampled
from ..plants.mujoco_plant import INTEGRATORS
from .controller import GraspController
from .plan import grasp_plan
from .result import GraspResult

__all__ = ["GraspConfig", "run_grasp", "load_grasp_config", "joint_gains"]


def joint_gains(hand: Hand, by_position: tuple[float, ...]) -> np.ndarray:
    """(nv,) a gain per joint from its place in its digit: (MCP, PIP or thumb IP, DIP) values."""
    out = np.zeros(hand.nv)
    for idx in hand.digits.values():
        for position, joint in enumerate(idx):
            out[joint] = by_position[min(position, len(by_position) - 1)]
    return out


_GAIN_KEYS = ("KD", "stiffness")


@dataclass(frozen=True)
class GraspConfig:
    """Everything a grasp run depends on (defaults: the scenario of ``prosthand grasp``).

    Attributes:
        object_mass: The rod's mass, kg (never told to the controller). friction: Pad-rod Coulomb coefficient.
        object_size: The rod's edges along X, Y, Z, m (default 10 x 100 x 10 mm).
        duration: Simulated time, s. release_time: When the support goes, s (in (0, duration)).
        approach_time: End of the approach (the plan's tf), s.
        rate: Control rate, Hz. timestep: MuJoCo's step, s (the control period a whole number of it).
        integrator: MuJoCo's integrator, ``"RK4"`` (the default: free motion within 4e-14 deg of the
            Pinocchio plant over 20 s) or ``"implicitfast"`` (about 3 times cheaper a step with the rod
            held, but first order: 0.009 deg off within 5 s) or ``"Euler"``.
        squeeze: The thumb's squeeze force, N (each finger takes a quarter).
        ramp_time: Rise time of the squeeze once every pad touches, s.
        Lambda: The adaptive law's Lambda, 1/s. Gamma_inv: its adaptation rate.
        KD: The law's K_D per joint place in the digit (MCP, PIP or IP, DIP), N m s/rad.
        stiffness: K_P per joint place, N m/rad.
        gamma_mass: Rate of the object-level mass estimate (0: off, the default; see the README).
        drop_distance: Displacement from the release pose that counts as a drop, m.
        output_rate: Rate of the saved histories, Hz. seed: Recorded (the scenario draws no random numbers).

    Raises:
        ConfigError: A value that is not a positive finite number (named by its key), a release time
            not inside (0, duration), or a rate that is not a whole number of plant steps.
    """

    object_mass: float = 0.05
    friction: float = 0.8
    object_size: tuple[float, float, float] = (0.010, 0.100, 0.010)
    duration: float = 10.0
    release_time: float = 4.0
    approach_time: float = 3.0
    rate: float = 2000.0
    timestep: float = 5e-4
    integrator: str = "RK4"
    squeeze: float = 3.0
    ramp_time: float = 0.5
    Lambda: float = 10.0
    Gamma_inv: float = 3e-3
    KD: tuple[float, float, float] = (0.006, 0.004, 0.002)
    stiffness: tuple[float, float, float] = (2.0, 1.0, 0.5)
    gamma_mass: float = 0.0
    drop_distance: float = 0.010
    output_rate: float = 200.0
    seed: int = 0

    def __post_init__(self) -> None:
        self.rod()  # the object's own checks (object.mass, object.friction, object.size)
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("object_mass", "friction", "object_size", "seed", "integrator"):
                continue
            values = value if f.name in _GAIN_KEYS else (value,)
            if f.name in _GAIN_KEYS and (not isinstance(value, (tuple, list)) or len(value) != 3):
                raise ConfigError(f.name, f"expected three numbers (MCP, PIP or IP, DIP), got {value!r}", value)
            for x in values:
                zero_ok = f.name == "gamma_mass"
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) \
                        or x < 0 or (x == 0 and not zero_ok):
                    raise ConfigError(f.name, f"expected a positive finite number, got {x!r}", value)
            if f.name in _GAIN_KEYS:
                object.__setattr__(self, f.name, tuple(float(x) for x in value))
        if self.integrator not in INTEGRATORS:
            raise ConfigError("integrator", f"expected one of {', '.join(INTEGRATORS)}, got {self.integrator!r}",
                              self.integrator)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError("seed", f"expected an integer >= 0, got {self.seed!r}", self.seed)
        if not self.release_time < self.duration:
            raise ConfigError("release_time", f"{self.release_time:g} s is not before the end of the run "
                              f"(duration {self.duration:g} s)", self.release_time)
        if self.duration > 600.0:
            raise ConfigError("duration", f"{self.duration:g} s is more than 600 s of contact simulation",
                              self.duration)
        ratio = 1.0 / (self.rate * self.timestep)
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ConfigError("rate", f"the control period 1/{self.rate:g} s is not a whole number of "
                              f"timestep = {self.timestep:g} s", self.rate)
        periods = self.duration * self.rate
        if abs(periods - round(periods)) > 1e-6 * periods:
            raise ConfigError("duration", f"{self.duration:g} s is not a whole number of control periods at "
                              f"{self.rate:g} Hz", self.duration)

    def rod(self) -> Rod:
        """The :class:`~prosthand.plants.Rod` of this configuration (at the scene's rod pose)."""
        return Rod(mass=self.object_mass, friction=self.friction, size=tuple(self.object_size))

    def to_dict(self) -> dict[str, Any]:
        """The configuration as a plain dict (:func:`load_grasp_config`'s table reads it back)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    def with_options(self, **given) -> "GraspConfig":
        """A copy with the given keys replaced (``None`` values are ignored)."""
        return replace(self, **{k: (tuple(v) if isinstance(v, list) else v) for k, v in given.items()
                                if v is not None})


def load_grasp_config(path: str | Path | None) -> GraspConfig:
    """A :class:`GraspConfig` from a TOML file with a ``[grasp]`` table of its keys (``None``: the defaults).

    Raises:
        ConfigError: A missing or unreadable file, bad TOML, an unknown key or a bad value.
    """
    if path is None:
        return GraspConfig()
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError("config", f"cannot read {path}: {exc.strerror if isinstance(exc, OSError) else exc}",
                          str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("config", f"{path} is not valid TOML: {exc}", str(path)) from None
    table = data.get("grasp", {})
    expected = f"expected a [grasp] table of {', '.join(f.name for f in fields(GraspConfig))}"
    if not isinstance(table, Mapping):
        raise ConfigError("grasp", f"is not a table in {path}; {expected}", table)
    unknown = sorted(set(data) - {"grasp"})
    if unknown:
        raise ConfigError(unknown[0], f"unknown table or key in {path}; {expected}", unknown[0])
    unknown = sorted(set(table) - {f.name for f in fields(GraspConfig)})
    if unknown:
        raise ConfigError(f"grasp.{unknown[0]}", f"unknown key in {path}; {expected}", unknown[0])
    return GraspConfig().with_options(**table)


def build_controller(hand: Hand, config: GraspConfig, directions: dict[str, np.ndarray]) -> GraspController:
    """The grasp controller of `config` (the paper's law with the configured gains, on `hand`'s structure)."""
    gains = Gains.create(hand.nv, hand.n_parameters, Lambda=config.Lambda, KD=joint_gains(hand, config.KD),
                         Gamma_inv=config.Gamma_inv)
    return GraspController(hand, AdaptiveController(hand, gains), directions, squeeze=config.squeeze,
                           gamma_mass=config.gamma_mass, ramp_time=config.ramp_time,
                           stiffness=joint_gains(hand, config.stiffness))


def run_grasp(hand: Hand | None = None, config: GraspConfig = GraspConfig(), *,
              progress: Callable[[float], None] | None = None) -> GraspResult:
    """Simulate the grasp of `config` on `hand` (default the embedded hand) with the MuJoCo contact plant.

    Returns:
        The :class:`~prosthand.contact.result.GraspResult`.

    Raises:
        ConfigError: A bad configuration. URDFError: The hand has no fingertip pads.
        SimulationError: A fault (penetration blow-up, non-finite state), with the time and digit; its
            ``partial`` is the :class:`GraspResult` so far.
    """
    hand = load_hand() if hand is None else hand
    expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
    expect_type("config", config, GraspConfig, "a prosthand.contact.GraspConfig")
    if progress is not None and not callable(progress):
        raise InputError("progress", "expected a function of the completed fraction", progress)
    rod = config.rod()
    plant = MujocoPlant(hand, rod, timestep=config.timestep, integrator=config.integrator)
    plan, geometry = grasp_plan(hand, rod, plant.pad_radius, config.approach_time)
    controller = build_controller(hand, config, {d: -n for d, n in geometry.normal.items()})
    n = int(round(config.duration * config.rate))
    keep = max(1, int(round(config.rate / min(config.output_rate, config.rate))))
    log: list[tuple] = []

    def observe(k: int, t: float) -> None:
        controller.sense_contacts(plant.touching())
        if t >= config.release_time - 1e-12 and plant.support_active:
            plant.release_support()
        if k % keep == 0 or k == n:
            c = plant.contacts()
            log.append((t, plant.object_pose(), c.force, c.normal, c.tangential, c.in_contact, c.point))

    started = time.perf_counter()
    meta = {"scenario": "grasp", "config": config.to_dict(), "pad_radius": plant.pad_radius,
            "effort": hand.effort.tolist()}
    try:
        simulation = run_sampled(plant, controller, plan, duration=config.duration, rate=config.rate,
                                 observe=observe, progress=progress, output_rate=config.output_rate, metadata=meta)
    except SimulationError as exc:
        partial = None
        if exc.partial is not None and len(log):
            partial = GraspResult.from_log(exc.partial, log, config, list(hand.digits), time.perf_counter() - started)
        raise SimulationError(str(exc), time=exc.time, joint=exc.joint, partial=partial) from None
    return GraspResult.from_log(simulation, log, config, list(hand.digits), time.perf_counter() - started)
