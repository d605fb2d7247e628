"""The simulation's configuration: a validated dataclass, loadable from TOML.

The default is the paper's scenario (docs/model.md). A TOML file overrides any
part of it; unknown keys are errors (a typo must not silently fall back to a
default). Every key, with its default::

    controller = "adaptive"        # adaptive | computed-torque | pd | adaptive-natural | composite-gradient
                                   # | composite-natural (prosthand.identification)
    model = "nominal"              # computed torque's model: nominal (the URDF as given) | true (the plant's)
    params = "standard"            # standard (Pinocchio, 10 per body) | base (closed form)

    [gains]
    Lambda = 10.0                  # 1/s, number or one per joint (hand joint order)
    KD = 0.01                      # N m s/rad, number or one per joint
    Gamma_inv = 3e-3               # adaptation rate, number or one per parameter
    # Kp, Kv: computed torque (1/s^2, 1/s; default Lambda^2, 2 Lambda) and
    # PD (N m/rad, N m s/rad; default KD Lambda, KD)
    # gamma, prior_density_scale, filter_rate, prediction_gain, information_rate: the natural and composite
    # laws (prosthand.identification; unset: their defaults)

    [plan]                         # the paper's Table 1; see prosthand.planning.PaperScenario.from_dict
    # kind = "fingertip"           # paper | fingertip (any hand; prosthand.fingertips) | joint-cubic
                                   # (unset: paper where the hand has the paper's digits, else joint-cubic)
    ik = "closed-form"             # the paper plan's IK: closed-form | numerical
    limits = "report"              # report (paper plan's default: excursions reported) | respect (kept inside;
                                   # fingertip plans' default)
    tf = 20.0
    [plan.thumb]
    start = [0.035, 0.060]
    end = [0.0495, 0.060]

    [plant]
    mass_scale = 1.0               # or a table: {little = 2.0, index_distal = 0.5}
    inertia_scale = "mass"         # "mass" (same as mass_scale), a number, or a table
    com_shift = {}                 # m, body frame: {index_distal = [0.002, 0.0, 0.0], thumb = [...]}
    torque_limit = false           # saturate at the URDF's effort limits
    noise_q = 0.0                  # rad (standard deviation)
    noise_v = 0.0                  # rad/s
    [plant.disturbance]            # tau_dis = bias + amplitude sin(2 pi frequency t + phase)
    bias = 0.0
    amplitude = 0.0
    frequency = 0.0
    phase = 0.0

    [simulation]
    duration = 20.0                # s
    control = "continuous"         # continuous | sampled
    method = "imex"                # imex | scipy-radau (reference integrator, continuous control, slow)
    rate = 1000.0                  # Hz, sampled control
    dt = 1e-3                      # s, largest plant substep of sampled control
    tolerance = 7e-5               # local error tolerance of the adaptive step (see SimulationOptions)
    velocity_scale = 0.003         # s: the velocity tolerance is tolerance / velocity_scale
    velocity_rtol = 3e-3           # ... plus velocity_rtol times the joint speed
    initial_step = 1e-5            # s
    max_step = 0.1                 # s
    max_growth = 2.0               # largest step growth factor
    jacobian_every = 5             # steps between refreshes of the law's Jacobian in q_dot
    position_jacobian_every = 20   # ... and in q
    reference_spacing = 0.02       # s, knots of the tabulated reference
    output_rate = 50.0             # Hz, the uniform grid of the results (and of the output files)
    noise_rate = 1000.0            # Hz, the grid the measurement noise is drawn on
    max_speed = 1e4                # rad/s: faster is a blow-up
    seed = 0
    # q0 = [...], v0 = [...]       # initial state, one per joint (default zeros)
    # fixed_step = 1e-4            # s: fixed steps, no error control (default: adaptive)

``model`` is the model computed torque (eq. 31) is built on: ``"nominal"``, the default, is
the URDF as given while the plant carries ``[plant]``'s perturbation (the honest baseline:
what a controller designer knows); ``"true"`` is the perturbed plant's own model (the ideal,
known-parameter baseline). The two coincide when nothing is perturbed. It is a top-level key
next to ``controller`` (not a ``[controller]`` table), so that files written before it keep
working unchanged. The adaptive law is always built on the nominal model, of which it uses only
the regressor's structure (never a parameter value: it starts from pi_hat = 0), and PD has no
model: for them ``model = "true"`` is refused (it would change nothing, and a reader would think
it did), and ``"nominal"`` is accepted.
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from .control import DEFAULT_GAMMA_INV, DEFAULT_KD, DEFAULT_LAMBDA
from .control.base import check_gain
from ._arrays import numbers
from ._reading import expect_type, read_regular
from .errors import ConfigError
from .fingertips import PLAN_OPTIONS, plan_options
from .planning import PaperScenario
from .simulation import Disturbance, Perturbation, PlantOptions, SimulationOptions

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["GainsConfig", "SimulateConfig", "load_config", "to_toml", "CONTROLLERS", "MODELS", "PARAMS", "MAX_CONFIG_BYTES"]

CONTROLLERS = ("adaptive", "computed-torque", "pd", "adaptive-natural", "composite-gradient", "composite-natural")
MODELS = ("nominal", "true")
PARAMS = ("standard", "base")
MAX_CONFIG_BYTES = 1_000_000
"""Largest configuration file read, bytes (one that sets every key is a few kB: a million is no configuration)."""


@dataclass(frozen=True)
class GainsConfig:
    """Gains as configured: numbers or per-joint / per-parameter lists (Gamma_inv also a matrix).

    Each entry is checked here (finite, positive, at most :data:`prosthand.control.base.MAX_GAIN`);
    the lengths when the law is built for a hand.

    Raises:
        ConfigError: A gain of the wrong type or out of range, named ``gains.<name>``.
    """

    Lambda: Any = DEFAULT_LAMBDA
    KD: Any = DEFAULT_KD
    Gamma_inv: Any = DEFAULT_GAMMA_INV
    Kp: Any = None
    Kv: Any = None
    gamma: Any = None  # natural law's rate; prior, filter and prediction gain: prosthand.identification
    prior_density_scale: Any = None
    filter_rate: Any = None
    prediction_gain: Any = None
    information_rate: Any = None

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None or f.name in ("Lambda", "KD", "Gamma_inv"):
                check_gain(f"gains.{f.name}", value, matrix=f.name == "Gamma_inv")


@dataclass(frozen=True)
class SimulateConfig:
    """Everything ``prosthand simulate`` runs (defaults: the paper's scenario).

    Attributes:
        controller: "adaptive", "computed-torque" or "pd".
        model: Computed torque's model, "nominal" (the URDF as given) or "true" (the perturbed
            plant's); "true" is refused for the other laws (see the module docstring).
        params: "standard" or "base" (the adaptive law's parameterisation).
        gains: :class:`GainsConfig`.
        plan: The ``[plan]`` table, passed to ``PaperScenario.from_dict`` (empty: the paper's).
        plant: :class:`~prosthand.simulation.PlantOptions`.
        simulation: :class:`~prosthand.simulation.SimulationOptions`.
    """

    controller: str = "adaptive"
    model: str = "nominal"
    params: str = "standard"
    gains: GainsConfig = field(default_factory=GainsConfig)
    plan: Mapping[str, Any] = field(default_factory=dict)
    plant: PlantOptions = field(default_factory=PlantOptions)
    simulation: SimulationOptions = field(default_factory=SimulationOptions)

    def __post_init__(self) -> None:
        for key, value, cls in (("gains", self.gains, GainsConfig), ("plan", self.plan, Mapping),
                                ("plant", self.plant, PlantOptions),
                                ("simulation", self.simulation, SimulationOptions)):
            expect_type(key, value, cls, f"a {cls.__name__}", ConfigError)
        times = {key: self.plan[key] for key in ("t0", "tf") if key in self.plan}
        if times:  # checked now (the digit tables need the hand: prosthand.experiment.build_plan)
            PaperScenario.from_dict(times)
        plan_options(self.plan)  # kind, ik, limits
        if self.controller not in CONTROLLERS:
            raise ConfigError("controller", f"expected one of {', '.join(CONTROLLERS)}", self.controller)
        if self.model not in MODELS:
            raise ConfigError("model", f"expected one of {', '.join(MODELS)}", self.model)
        if self.model == "true" and self.controller != "computed-torque":
            raise ConfigError("model", f"'true' applies to computed-torque only; the {self.controller} law "
                              + ("never reads the model's parameter values (it estimates them)"
                                 if self.controller != "pd" else "has no model"), self.model)
        if self.params not in PARAMS:
            raise ConfigError("params", f"expected one of {', '.join(PARAMS)}", self.params)

    def with_options(self, **changes: Any) -> "SimulateConfig":
        """A copy with command-line overrides (None values are ignored): controller, model, params,
        duration (s), seed, output_rate (Hz), mass_scale, plan_kind (``[plan] kind``: "paper",
        "fingertip" or "joint-cubic").

        `mass_scale` replaces ``plant.mass_scale``: a number (every body), a mapping of digit or body
        names to numbers, or a sequence of those (the repeated ``--mass-scale``), merged: either one
        number alone or mappings naming each digit or body once.

        Raises:
            ConfigError: An unknown option, or a value out of its range (checked as in a file:
                e.g. ``simulation.duration`` within its bounds, ``plant.mass_scale`` within
                [MIN_SCALE, MAX_SCALE] of :mod:`prosthand.simulation.plant`, ``model = "true"``
                with computed torque only), a number given with names or a name given twice.
        """
        given = {key: value for key, value in changes.items() if value is not None}
        unknown = [key for key in given if key not in ("controller", "model", "params", "duration", "seed",
                                                       "output_rate", "mass_scale", "plan_kind")]
        if unknown:
            raise ConfigError(unknown[0], "is not an option of the simulation")
        # controller and model together: an override of one must not be checked against the other's old value
        out = replace(self, **{key: given[key] for key in ("controller", "model", "params") if key in given})
        simulation = {key: given[key] for key in ("duration", "seed", "output_rate") if key in given}
        if simulation:
            out = replace(out, simulation=replace(out.simulation, **simulation))
        if "plan_kind" in given:
            out = replace(out, plan={**out.plan, "kind": given["plan_kind"]})
        if "mass_scale" in given:
            out = replace(out, plant=replace(out.plant, perturbation=replace(
                out.plant.perturbation, mass_scale=_merged_scales("plant.mass_scale", given["mass_scale"]))))
        return out

    def to_dict(self) -> dict[str, Any]:
        """The configuration as plain data (stored with the results)."""
        pert, dist = self.plant.perturbation, self.plant.disturbance
        return {"controller": self.controller, "model": self.model, "params": self.params,
                "gains": {f.name: getattr(self.gains, f.name) for f in fields(self.gains)},
                "plan": dict(self.plan),
                "plant": {"mass_scale": pert.mass_scale, "inertia_scale": pert.inertia_scale or "mass",
                          "com_shift": {name: list(shift) for name, shift in pert.com_shift.items()},
                          "torque_limit": self.plant.torque_limit, "noise_q": self.plant.noise_q,
                          "noise_v": self.plant.noise_v,
                          "disturbance": {f.name: getattr(dist, f.name) for f in fields(dist)}},
                "simulation": {f.name: getattr(self.simulation, f.name) for f in fields(self.simulation)}}


def _merged_scales(key: str, scales: Any) -> Any:
    """One scale from a sequence of numbers and name -> number mappings (anything else: itself)."""
    if not isinstance(scales, (list, tuple)):
        return scales
    if len(scales) == 1:
        return scales[0]
    if not all(isinstance(part, Mapping) for part in scales):
        raise ConfigError(key, "a plain number scales every body: give it alone, or only NAME=X entries", scales)
    merged: dict[str, Any] = {}
    for part in scales:
        for name, value in part.items():
            if name in merged:
                raise ConfigError(f"{key}.{name}", f"is given twice ({merged[name]!r} and {value!r})", value)
            merged[name] = value
    return merged


def _table(parent: str, data: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ConfigError(parent, f"expected a table, got {type(data).__name__}", data)
    unknown = [k for k in data if k not in allowed]
    if unknown:
        raise ConfigError(f"{parent}.{unknown[0]}" if parent else unknown[0],
                          f"unknown key; expected one of {', '.join(allowed)}", unknown[0])
    return dict(data)


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(key, f"expected a number, got {value!r}", value)
    return float(value)


def _scale(key: str, value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _number(f"{key}.{k}", v) for k, v in value.items()}
    return _number(key, value)


def from_dict(data: Mapping[str, Any], *, source: str = "<dict>") -> SimulateConfig:
    """A :class:`SimulateConfig` from TOML-shaped data (keys as in the module docstring).

    Args:
        data: The tables, as ``tomllib`` reads them. source: Where they came from, for messages.

    Raises:
        ConfigError: An unknown key, or a value of the wrong type or out of its range (named by key).
    """
    if not isinstance(data, Mapping):
        raise ConfigError(source, f"expected a table of settings, got {type(data).__name__}", data)
    top = _table("", data, ("controller", "model", "params", "gains", "plan", "plant", "simulation"))
    default = SimulateConfig()
    gains = GainsConfig(**_table("gains", top.get("gains", {}), tuple(f.name for f in fields(GainsConfig))))
    plant_t = _table("plant", top.get("plant", {}), ("mass_scale", "inertia_scale", "com_shift", "torque_limit",
                                                       "noise_q", "noise_v", "disturbance"))
    inertia = plant_t.get("inertia_scale", "mass")
    shift = plant_t.get("com_shift", {})
    if not isinstance(shift, Mapping):
        raise ConfigError("plant.com_shift", "expected a table of digit or body names to [x, y, z], m", shift)
    pert = Perturbation(mass_scale=_scale("plant.mass_scale", plant_t.get("mass_scale", 1.0)),
                        inertia_scale=None if inertia == "mass" else _scale("plant.inertia_scale", inertia),
                        com_shift={str(k): tuple(float(x) for x in numbers(f"plant.com_shift.{k}", v, ConfigError))
                                   for k, v in shift.items()})
    dist_t = _table("plant.disturbance", plant_t.get("disturbance", {}), tuple(f.name for f in fields(Disturbance)))
    torque_limit = plant_t.get("torque_limit", False)
    if not isinstance(torque_limit, bool):
        raise ConfigError("plant.torque_limit", "expected true or false", torque_limit)
    noise = {k: _number(f"plant.{k}", plant_t.get(k, 0.0)) for k in ("noise_q", "noise_v")}  # ranges: PlantOptions
    plant = PlantOptions(perturbation=pert, disturbance=Disturbance(**dist_t), torque_limit=torque_limit, **noise)
    sim_t = _table("simulation", top.get("simulation", {}), tuple(f.name for f in fields(SimulationOptions)))
    simulation = replace(default.simulation, **sim_t)
    plan = top.get("plan", {})
    if not isinstance(plan, Mapping):
        raise ConfigError("plan", "expected a table", plan)
    try:
        return SimulateConfig(controller=top.get("controller", default.controller),
                              model=top.get("model", default.model), params=top.get("params", default.params),
                              gains=gains, plan=dict(plan),
                              plant=plant, simulation=simulation)
    except TypeError as exc:
        raise ConfigError(source, f"invalid configuration ({exc})") from None


def load_config(path: str | Path | None) -> SimulateConfig:
    """Read a TOML configuration file (``None``: the defaults).

    Only a regular file of at most :data:`MAX_CONFIG_BYTES` is read (a FIFO, a device or a folder
    is refused without blocking; see :mod:`prosthand._reading`).

    Raises:
        ConfigError: Not a path, not a regular file, too large, unreadable, not UTF-8, TOML syntax
            error, unknown key or invalid value.
    """
    if path is None:
        return SimulateConfig()

    def bad(message: str) -> ConfigError:
        return ConfigError(str(path), message, str(path))

    data = read_regular(path, MAX_CONFIG_BYTES, bad, what="configurations")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise bad(f"cannot read the configuration (byte 0x{data[exc.start:exc.start + 1].hex()} at offset "
                  f"{exc.start} is not UTF-8)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), f"invalid TOML ({exc})", str(path)) from None
    return from_dict(data, source=str(path))


# The TOML dump (``prosthand config --dump``) ------------------------------------------------------------
_KEY_COMMENTS: dict[str, str] = {
    "controller": "adaptive | computed-torque | pd | adaptive-natural | composite-gradient | composite-natural",
    "model": "computed torque's model: nominal (the URDF as given, the honest baseline) | true (the plant's)",
    "params": "the adaptive law's parameters: standard (Pinocchio, 10 per body) | base (closed form)",
    "gains.Lambda": "1/s, sliding-surface gain: a number or one per joint (info --json joint_names order)",
    "gains.KD": "N m s/rad, feedback on r: a number or one per joint",
    "gains.Gamma_inv": "adaptation rate: a number, one per parameter, or a matrix",
    "gains.Kp": "computed torque 1/s^2 (unset: Lambda^2); PD N m/rad (unset: KD Lambda); number or per joint",
    "gains.Kv": "computed torque 1/s (unset: 2 Lambda); PD N m s/rad (unset: KD); number or per joint",
    "gains.gamma": "natural laws' rate, 1/(N m rad) (unset: 1e4)",
    "gains.prior_density_scale": "natural laws' prior: the URDF's geometry at this x its mean density (unset: 3)",
    "gains.filter_rate": "composite laws: bandwidth of the torque and regressor filters, 1/s (unset: 5)",
    "gains.prediction_gain": "composite laws: weight kappa of the prediction error, rad/s per N m (unset: 100)",
    "gains.information_rate": "composite laws: rate of their information gain (unset: 5e-3; kappa x it ~ 1/s)",
    "plan.kind": "paper (Table 1, planar digits) | fingertip (fingertip cubics by numerical IK, any hand) | "
                 "joint-cubic; unset: paper where the hand has the paper's digits, else joint-cubic",
    "plan.ik": "the paper plan's IK: closed-form | numerical (Pinocchio; the same plan on planar digits)",
    "plan.limits": "report (the plan as given, limit excursions reported; default of the paper's plan) | "
                   "respect (end points moved inside the joint limits; default of fingertip plans)",
    "plan.t0": "s, start of the plan",
    "plan.tf": "s, end of the plan",
    "plan.start": "tip (X, Y) at t0 in the digit's plane, m (kind = fingertip: x, y, z in the root frame)",
    "plan.end": "tip (X, Y) at tf, m",
    "plan.phi_start": "tip orientation at t0 (3-link digits), rad (or phi_start_deg, deg)",
    "plan.phi_end": "tip orientation at tf, rad (or phi_end_deg, deg)",
    "plan.elbow": "up (beta <= 0) | down (beta >= 0)",
    "plant.mass_scale": "true masses / URDF's: a number, or a table {little = 3.0, little_distal = 0.5}",
    "plant.inertia_scale": "\"mass\" (same as mass_scale), a number, or a table",
    "plant.com_shift": "m, centre-of-mass shift in the body frame: {} or {index_distal = [0.002, 0.0, 0.0]}",
    "plant.torque_limit": "saturate the torque at the URDF's effort limits",
    "plant.noise_q": "rad, standard deviation of the angle measurement noise",
    "plant.noise_v": "rad/s, standard deviation of the speed measurement noise",
    "plant.disturbance.bias": "N m, tau_dis = bias + amplitude sin(2 pi frequency t + phase); number or per joint",
    "plant.disturbance.amplitude": "N m, number or per joint",
    "plant.disturbance.frequency": "Hz",
    "plant.disturbance.phase": "rad",
    "simulation.duration": "s, simulated time from the plan's t0",
    "simulation.dt": "s, largest plant substep of sampled control",
    "simulation.control": "continuous | sampled",
    "simulation.method": "imex | scipy-radau: the integrator of continuous control (scipy-radau: the slow reference)",
    "simulation.rate": "Hz, control rate of sampled control",
    "simulation.seed": "seed of the measurement-noise generator",
    "simulation.noise_rate": "Hz, the grid the measurement noise is drawn on (held in between)",
    "simulation.q0": "rad, initial angles, one per joint (unset: zeros; the joint cubic's start on other hands)",
    "simulation.v0": "rad/s, initial speeds, one per joint (unset: zeros)",
    "simulation.max_speed": "rad/s: faster is a blow-up",
    "simulation.tolerance": "local error tolerance of the adaptive step, rad on q",
    "simulation.velocity_scale": "s: the velocity tolerance is tolerance / velocity_scale",
    "simulation.velocity_rtol": "... plus velocity_rtol times the joint speed",
    "simulation.initial_step": "s, first step",
    "simulation.max_step": "s, largest step",
    "simulation.max_growth": "largest step growth factor",
    "simulation.fixed_step": "s: fixed steps without error control (unset: adaptive steps)",
    "simulation.jacobian_every": "steps between refreshes of the law's Jacobian in q_dot",
    "simulation.position_jacobian_every": "steps between refreshes of the law's Jacobian in q",
    "simulation.reference_spacing": "s, knot spacing of the tabulated reference",
    "simulation.output_rate": "Hz, the uniform time grid of the results",
}
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def to_toml(config: SimulateConfig | None = None) -> str:
    """`config` (default: ``SimulateConfig()``) as a TOML file with every key and a comment per key.

    What ``prosthand config --dump`` prints. ``load_config`` reads it back into an equal
    configuration. A key whose value is unset (``None``: ``gains.Kp``, ``simulation.q0``, ...) has
    no TOML form: it is written commented out. An empty ``[plan]`` (the paper's Table 1) is written
    as the paper's values, commented out, so that every key shows.

    Returns:
        The TOML text (ends with a newline).

    Raises:
        InputError: `config` is not a SimulateConfig.
    """
    config = SimulateConfig() if config is None else config
    expect_type("config", config, SimulateConfig, "a SimulateConfig")
    data = config.to_dict()
    lines = ["# prosthand simulate configuration: every key, its value and what it means (prosthand config --dump).",
             "# Use it with prosthand simulate --config FILE; a key left out keeps its default."]
    lines += _toml_keys("", {k: data[k] for k in ("controller", "model", "params")})
    lines += ["", "[gains]", *_toml_keys("gains", data["gains"])]
    lines += ["", *_toml_plan(data["plan"])]
    plant = dict(data["plant"])
    disturbance = plant.pop("disturbance")
    lines += ["", "[plant]", *_toml_keys("plant", plant)]
    lines += ["", "[plant.disturbance]", *_toml_keys("plant.disturbance", disturbance)]
    lines += ["", "[simulation]", *_toml_keys("simulation", data["simulation"])]
    return "\n".join(lines) + "\n"


def _toml_plan(plan: Mapping[str, Any]) -> list[str]:
    """The ``[plan]`` table: its keys, or (empty) the paper's, commented out."""
    prefix = "" if plan else "# "
    shown = plan if plan else PaperScenario.from_dict({}).to_dict()
    lines = ["[plan]  # " + ("the plan tracked" if plan else "empty: the paper's Table 1, shown commented out")]
    scalars = ("t0", "tf") + PLAN_OPTIONS
    if not plan:
        lines += ["# " + line for line in _toml_keys("plan", {"kind": "paper", "ik": "closed-form", "limits": "report"})]
    lines += [prefix + line for line in _toml_keys("plan", {k: v for k, v in shown.items() if k in scalars})]
    for digit, table in ((k, v) for k, v in shown.items() if k not in scalars):
        lines += [f"{prefix}[plan.{_toml_key(digit)}]"]
        lines += [prefix + line for line in _toml_keys("plan", table)]
    return lines


def _toml_keys(table: str, values: Mapping[str, Any]) -> list[str]:
    """``key = value  # comment`` lines (an unset value commented out)."""
    lines = []
    for key, value in values.items():
        comment = _KEY_COMMENTS.get(f"{table}.{key}" if table else key, "")
        text = "# " + _toml_key(key) + " = (unset)" if value is None else f"{_toml_key(key)} = {_toml_value(value)}"
        lines.append(f"{text:<40} # {comment}" if comment else text)
    return lines


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key)


def _toml_value(value: Any) -> str:
    """A TOML value: JSON's strings, numbers and arrays are TOML's; tables are written inline."""
    if hasattr(value, "tolist"):  # a numpy array or scalar given through the API
        value = value.tolist()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{_toml_key(str(k))} = {_toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, (str, int, float)):
        return json.dumps(value)  # floats as repr (1e-05, 10000.0): valid TOML
    raise ConfigError("config", f"cannot write {type(value).__name__} {value!r} as TOML", value)
