"""Identification as a product: a physical prior, the base parameters estimated against true, and a URDF
with the estimated inertials.

- :func:`geometry_prior`: the standard parameters of the URDF's collision geometry filled at a
  guessed uniform density (every body a physical rigid body): the natural law's start.
- :func:`base_parameter_table`: per digit, the identifiable (base) combinations K pi of an
  estimate against the plant's own K pi (K: the structural base map, closed form on planar chains,
  numerical elsewhere).
- :func:`urdf_with_parameters`: the hand's own URDF text with every moving link's ``<inertial>``
  replaced by an estimate (everything else kept), which loads back through ``load_hand`` without a
  warning; :func:`write_urdf` writes it atomically.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ._arrays import vector
from ._reading import expect_type
from .errors import ChainError, ConfigError, InputError
from .model import Hand
from .model.parameters import check_consistency

__all__ = ["DEFAULT_PRIOR_DENSITY_SCALE", "DEFAULT_INFORMATION_RATE", "plan_information", "information_gain", "information_metric", "excitation_information", "geometry_prior", "mean_density", "BaseParameter", "base_parameter_table",
           "base_map", "worst_base_error", "urdf_with_parameters", "write_urdf", "CONSISTENT_LAWS", "build_law", "PLANS", "Identification", "identify"]

DEFAULT_PRIOR_DENSITY_SCALE = 3.0
"""The default prior's density over the URDF's mean density (its moving mass over its moving collision
volume): "wrong by x3", a pessimistic guess (the adaptive laws must recover from it)."""


DEFAULT_INFORMATION_RATE = 5e-3
"""rho of the composite laws' information gain (:func:`information_gain`): with kappa = 100 the
prediction term moves every base direction at about 0.5/s on the excitation plan."""


def _body_geometry(hand: Hand) -> list[list[tuple[float, pin.Inertia]]]:
    """Per moving body, (volume m^3, unit-density inertia about the joint frame) of each collision shape."""
    out: list[list[tuple[float, pin.Inertia]]] = [[] for _ in range(hand.nv)]
    for obj in hand.geometry_model("collision").geometryObjects:
        if obj.parentJoint == 0:
            continue
        shape = obj.geometry
        try:
            volume = float(shape.computeVolume())
            com = np.asarray(shape.computeCOM(), dtype=float)
            inertia = np.asarray(shape.computeMomentofInertiaRelatedToCOM(), dtype=float)
        except (AttributeError, RuntimeError):  # a shape coal cannot integrate
            continue
        if not (volume > 0 and np.all(np.isfinite(inertia))):
            continue
        unit = pin.Inertia(volume, com, inertia)  # density 1: mass = volume
        out[hand.model.joints[obj.parentJoint].idx_v].append((volume, obj.placement.act(unit)))
    return out


def mean_density(hand: Hand) -> float:
    """The URDF's mean density, kg/m^3: the moving bodies' total mass over their total collision volume.

    Raises:
        InputError: `hand` is not a Hand. ConfigError: a moving body without collision geometry of a volume.
    """
    expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
    shapes = _body_geometry(hand)
    _require_geometry(hand, shapes)
    volume = sum(v for body in shapes for v, _ in body)
    mass = float(sum(hand.model.inertias[i].mass for i in range(1, hand.model.njoints)))
    return mass / volume


def _require_geometry(hand: Hand, shapes) -> None:
    missing = [hand.body_names[k] for k, body in enumerate(shapes) if not body]
    if missing:
        raise ConfigError("gains.prior_density_scale", f"body '{missing[0]}' of {hand.urdf_path} has no collision "
                          "geometry with a volume (box, cylinder, sphere, capsule or a closed mesh), so the "
                          "geometry prior cannot fill it; give the law an initial estimate instead", missing[0])


def geometry_prior(hand: Hand, density_scale: float = DEFAULT_PRIOR_DENSITY_SCALE, *,
                   density: float | None = None) -> np.ndarray:
    """(10 nv,) standard parameters of the URDF's collision geometry filled at a uniform density.

    The density is `density` (kg/m^3) if given, else `density_scale` times :func:`mean_density`.
    Every body is a physical rigid body (a positive mass filling real shapes), whatever the URDF's
    own inertials say: a prior for the natural law.

    Raises:
        InputError: `hand` is not a Hand.
        ConfigError: A density (or scale) that is not a positive finite number, named with its value;
            a moving body without collision geometry (named).
    """
    expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
    key, value = ("density", density) if density is not None else ("gains.prior_density_scale", density_scale)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ConfigError(key, f"expected a positive finite number, got {value!r} (the prior must be a physical "
                          "body: a positive density)", value)
    shapes = _body_geometry(hand)
    _require_geometry(hand, shapes)
    rho = float(density) if density is not None else float(density_scale) * mean_density(hand)
    out = np.empty(10 * hand.nv)
    for k, body in enumerate(shapes):
        total = pin.Inertia.Zero()
        for _, unit in body:
            total += unit
        out[10 * k:10 * k + 10] = rho * total.toDynamicParameters()
    return out


# Base parameters against true ------------------------------------------------------------------

@dataclass(frozen=True)
class BaseParameter:
    """One identifiable combination of standard parameters.

    Attributes:
        name: Its name (e.g. ``"index.ZZ1R"``). digit: The digit it belongs to.
        true: K pi of the plant. estimate: K pi_hat. Units: kg, kg m or kg m^2 (see the name).
    """

    name: str
    digit: str
    true: float
    estimate: float

    def error(self, floor: float = 0.0) -> float:
        """|estimate - true| / max(|true|, floor): the relative error (floor: the near-zero scale)."""
        return abs(self.estimate - self.true) / max(abs(self.true), floor, 1e-300)


def base_map(hand: Hand) -> tuple[np.ndarray, list[str], list[str]]:
    """(K (k, 10 nv), names (k,), digits (k,)): the structural base map of `hand` (closed form on planar chains,
    with the lateral moments; numerical otherwise), K pi the identifiable combinations."""
    from .dynamics import ClosedFormHand, NumericalBase

    try:
        closed = ClosedFormHand(hand, lateral=True)
        k, names = closed.base_map(), closed.parameter_names()
    except ChainError:
        numerical = NumericalBase(hand)
        k, names = numerical.base_map(), numerical.parameter_names()
    digits = [_digit_of(hand, k_row) for k_row in k]
    return k, names, digits


def _digit_of(hand: Hand, row: np.ndarray) -> str:
    body = int(np.argmax(np.abs(row))) // 10  # a numerical base row has round-off (~1e-16) on other digits' bodies
    return hand.digit_of_joint(body)


def base_parameter_table(hand: Hand, plant: Hand, pi_hat) -> list[BaseParameter]:
    """Per digit, K pi_hat against K pi_plant (the plant's own standard parameters).

    Args:
        hand: The model whose structure defines K (the URDF as given). plant: The true model.
        pi_hat: (10 nv,) the estimate (standard parameters).

    Raises:
        InputError: An argument of the wrong type or shape.
    """
    expect_type("hand", hand, Hand, "a prosthand.Hand")
    expect_type("plant", plant, Hand, "a prosthand.Hand")
    pi_hat = vector("pi_hat", pi_hat, hand.n_parameters)
    k, names, digits = base_map(hand)
    true, est = k @ plant.parameters(), k @ pi_hat
    return [BaseParameter(n, d, float(t), float(e)) for n, d, t, e in zip(names, digits, true, est)]


def worst_base_error(table: list[BaseParameter], near_zero: float = 0.01) -> tuple[float, BaseParameter]:
    """The worst relative error of a table: |est - true| / max(|true|, near_zero * the digit's largest |true|)
    (the issue's "within 2 %, or 1 % of the digit's largest where near zero"), and its parameter."""
    largest: dict[str, float] = {}
    for p in table:
        largest[p.digit] = max(largest.get(p.digit, 0.0), abs(p.true))
    worst = max(table, key=lambda p: p.error(near_zero * largest[p.digit]))
    return worst.error(near_zero * largest[worst.digit]), worst


# URDF with the estimated inertials --------------------------------------------------------------

def _fmt(x: float) -> str:
    return repr(float(x))


def urdf_with_parameters(hand: Hand, pi) -> str:
    """The text of `hand`'s URDF with each moving link's ``<inertial>`` set to the (10 nv,) parameters `pi`.

    The inertial is written about the centre of mass (``<origin xyz>`` = c, no rotation), with the
    inertia about it; every other element and attribute of the file is kept. The result loads back
    through :func:`prosthand.load_hand` with ``parameters()`` equal to `pi` (to round-off).

    Raises:
        InputError: `pi` of the wrong shape, or a body that is not physically consistent (named): a URDF
            cannot hold it.
    """
    expect_type("hand", hand, Hand, "a prosthand.Hand")
    pi = vector("pi", pi, hand.n_parameters)
    bad = [b for b in check_consistency(pi, hand.body_names) if not b.consistent]
    if bad:
        raise InputError("pi", f"body '{bad[0].body}' is not physically consistent (pseudo-inertia eigenvalue "
                         f"{bad[0].min_eigenvalue:.3g}): a URDF cannot hold it", pi)
    text = Path(hand.urdf_path).read_text(encoding="utf-8")
    root = ET.fromstring(text)
    links = {link.get("name"): link for link in root.iter("link")}
    for k, body in enumerate(hand.body_names):
        inertia = pin.Inertia.FromDynamicParameters(pi[10 * k:10 * k + 10])
        link = links[body]
        # The joint frame is the link frame in a URDF (the child link's origin is its joint's).
        old = link.find("inertial")
        new = ET.Element("inertial")
        ET.SubElement(new, "origin", xyz=" ".join(_fmt(c) for c in inertia.lever), rpy="0 0 0")
        ET.SubElement(new, "mass", value=_fmt(inertia.mass))
        i3 = inertia.inertia
        ET.SubElement(new, "inertia", ixx=_fmt(i3[0, 0]), ixy=_fmt(i3[0, 1]), ixz=_fmt(i3[0, 2]),
                      iyy=_fmt(i3[1, 1]), iyz=_fmt(i3[1, 2]), izz=_fmt(i3[2, 2]))
        new.tail = old.tail if old is not None else None
        if old is not None:
            link.insert(list(link).index(old), new)
            link.remove(old)
        else:
            link.insert(0, new)
    folder = Path(hand.urdf_path).resolve().parent
    for mesh in root.iter("mesh"):  # relative mesh files stay found wherever the new file is written
        name = mesh.get("filename", "")
        if name and "://" not in name and not Path(name).is_absolute():
            mesh.set("filename", str(folder / name))
    comment = ("<!-- prosthand identify: the inertials of the moving links are estimates "
               "(pseudo-inertias positive definite); everything else is the original file. -->\n")
    body_text = ET.tostring(root, encoding="unicode")
    return '<?xml version="1.0"?>\n' + comment + body_text + "\n"


def write_urdf(hand: Hand, pi, path: str | Path) -> Path:
    """Write :func:`urdf_with_parameters` to `path` atomically (a temporary file renamed over it).

    Raises:
        InputError: As :func:`urdf_with_parameters`. OutputError: The file cannot be written.
    """
    from ._files import write_atomic

    text = urdf_with_parameters(hand, pi)
    return write_atomic(path, text.encode("utf-8"))


# The laws of this module, built from a configuration ------------------------------------------------

CONSISTENT_LAWS = ("adaptive-natural", "composite-gradient", "composite-natural")
"""Controller names built by :func:`build_law` (``prosthand.experiment.build_controller`` delegates)."""


def build_law(hand: Hand, config):
    """The natural or composite law of ``config.controller`` on `hand` (standard parameters), its gains from
    ``config.gains`` (gamma for adaptive-natural; prior_density_scale, filter_rate, prediction_gain,
    information_rate; unset: the defaults).

    Every law here starts from :func:`geometry_prior`; the composite laws' gain is the information gain of the
    default excitation plan (:func:`excitation_information`), the same on any plan they track.

    Raises:
        ConfigError: An unknown controller, ``params = "base"`` (these laws use the standard parameters:
            the pseudo-inertias need them), or a gain out of range (named).
    """
    from .control import Gains
    from .control.composite import (DEFAULT_FILTER_RATE, DEFAULT_PREDICTION_GAIN, CompositeGradientController,
                                    CompositeNaturalController)
    from .control.natural import DEFAULT_GAMMA, NaturalAdaptiveController

    name = config.controller
    if name not in CONSISTENT_LAWS:
        raise ConfigError("controller", f"expected one of {', '.join(CONSISTENT_LAWS)}", name)
    if config.params != "standard":
        raise ConfigError("params", f"the {name} law estimates the standard parameters (10 per body: the "
                          "pseudo-inertias need them); expected params = \"standard\"", config.params)
    g = config.gains
    gains = Gains.create(hand.nv, hand.n_parameters, Lambda=g.Lambda, KD=g.KD, Gamma_inv=g.Gamma_inv)
    density = _scalar("gains.prior_density_scale", g.prior_density_scale, DEFAULT_PRIOR_DENSITY_SCALE)
    prior = geometry_prior(hand, density)
    if name == "adaptive-natural":
        return NaturalAdaptiveController(hand, gains, prior, gamma=_scalar("gains.gamma", g.gamma, DEFAULT_GAMMA))
    composite = {"filter_rate": _scalar("gains.filter_rate", g.filter_rate, DEFAULT_FILTER_RATE),
                 "prediction_gain": _scalar("gains.prediction_gain", g.prediction_gain, DEFAULT_PREDICTION_GAIN)}
    rate = _scalar("gains.information_rate", g.information_rate, DEFAULT_INFORMATION_RATE)
    k, info = excitation_information(hand)
    if name == "composite-gradient":
        return CompositeGradientController(hand, Gains(gains.Lambda, gains.KD, information_gain(k, info, rate)),
                                           prior, **composite)
    # With the information metric the composite natural law has no gamma (its metric is Q plus a decaying
    # log-det barrier: prosthand.control.composite.CompositeNaturalController).
    return CompositeNaturalController(hand, gains, prior, information=information_metric(k, info, rate), **composite)


def _scalar(key: str, value, default: float) -> float:
    if value is None:
        return default
    a = np.asarray(value, dtype=float)
    if a.ndim != 0:
        raise ConfigError(key, f"expected one number, got {value!r}", value)
    return float(a)


# A run of identification ----------------------------------------------------------------------------

PLANS = ("excitation", "paper")
"""The plans ``prosthand identify`` runs: the multi-sine excitation plan, or the paper's (the experiment's)."""


@dataclass(frozen=True)
class Identification:
    """A finished identification run.

    Attributes:
        result: The :class:`~prosthand.simulation.SimulationResult`. plan, scenario: What was tracked.
        plant: The true model. controller: The law. estimate: (10 nv,) final standard parameters.
        table: The base parameters, estimated against true (:func:`base_parameter_table`).
        min_eigenvalue: Smallest pseudo-inertia eigenvalue of any body over the logged steps, kg m^2
            (> 0: physically consistent throughout). condition: cond(W^T W) of the plan's information
            matrix, per digit and for the hand (:func:`prosthand.excitation.information_condition`).
    """

    result: object
    plan: object
    scenario: str
    plant: Hand
    controller: object
    estimate: np.ndarray
    table: list[BaseParameter]
    min_eigenvalue: float
    condition: dict[str, float]

    @property
    def physically_consistent(self) -> bool:
        """Every body's pseudo-inertia positive definite at every logged step."""
        return bool(self.min_eigenvalue > 0)

    def info(self, hand: Hand, config) -> dict:
        """The JSON summary: scenario, controller, duration_s, wall_time_s, physically_consistent,
        min_pseudo_inertia_eigenvalue, worst_base_parameter_error (relative, with 1 % of the digit's largest
        as the floor for near-zero values), condition_numbers, base_parameters [name, digit, true, estimate],
        then the per-joint metrics and the run's identity as ``prosthand simulate --json`` gives them."""
        from .outputs import summary

        base = summary(self.result, self.scenario, config.controller, "standard")
        worst, parameter = worst_base_error(self.table)
        return {"scenario": self.scenario, "controller": config.controller, "duration_s": base["duration_s"],
                "wall_time_s": base["wall_time_s"], "steps": base["steps"],
                "physically_consistent": self.physically_consistent,
                "min_pseudo_inertia_eigenvalue": self.min_eigenvalue,
                "worst_base_parameter_error": worst, "worst_base_parameter": parameter.name,
                "condition_numbers": self.condition,
                "base_parameters": [{"name": p.name, "digit": p.digit, "true": p.true, "estimate": p.estimate}
                                    for p in self.table],
                **{k: v for k, v in base.items() if k not in ("scenario", "controller", "duration_s", "wall_time_s",
                                                             "steps", "params", "model")}}


def _estimates(controller, state: np.ndarray) -> np.ndarray:
    """(N, 10 nv) standard parameters of a state history, whatever the law's state."""
    estimate = getattr(controller, "estimate", None)
    return estimate(state) if estimate is not None else state


def identify(hand: Hand, config, *, plan: str = "excitation", duration: float | None = None,
             progress=None) -> Identification:
    """Run `config`'s law (default in ``prosthand identify``: composite-natural) on the excitation plan (or the
    paper's) against the perturbed plant, and compare the identifiable parameters with the plant's.

    Args:
        hand: The nominal model (the URDF as given). config: A ``SimulateConfig`` (controller, gains, plant).
        plan: ``"excitation"`` or ``"paper"``. duration: Simulated time, s (default: the configuration's
            for the paper's plan, 30 s for the excitation plan). progress: As ``experiment.run``.

    Raises:
        ConfigError: A controller without a standard-parameter estimate (pd, computed torque, params = "base"),
            an unknown plan, or invalid options. SimulationError: the run failed.
    """
    from dataclasses import replace

    from .excitation import DEFAULT_DURATION, excitation_plan, information_condition
    from .experiment import build_controller, build_plan
    from .simulation import check_simulation, perturbed_hand, simulate

    expect_type("hand", hand, Hand, "a prosthand.Hand")
    if plan not in PLANS:
        raise ConfigError("plan", f"expected one of {', '.join(PLANS)}", plan)
    if config.controller not in ("adaptive",) + CONSISTENT_LAWS or config.params != "standard":
        raise ConfigError("controller", f"{config.controller} (params = {config.params}) has no estimate of the "
                          "standard parameters to identify; expected adaptive (params = \"standard\"), "
                          f"{', '.join(CONSISTENT_LAWS)}", config.controller)
    plant = perturbed_hand(hand, config.plant.perturbation)
    options = config.simulation
    if plan == "excitation":
        length = DEFAULT_DURATION if duration is None else duration
        joint_plan, scenario = excitation_plan(hand, length), "excitation"
        options = replace(options, duration=length, q0=tuple(joint_plan.center))
    else:
        joint_plan, scenario = build_plan(hand, config)
        options = replace(options, duration=duration or options.duration)
    controller = build_controller(hand, config)
    check_simulation(plant, controller, joint_plan, options, config.plant)
    result = simulate(plant, controller, joint_plan, options, config.plant, progress=progress,
                      metadata={"scenario": scenario, "params": "standard", "config": config.to_dict()})
    history = _estimates(controller, result.state)
    eig = float(np.min(np.linalg.eigvalsh(pseudo_inertias_of(history))))
    table = base_parameter_table(hand, plant, history[-1])
    return Identification(result, joint_plan, scenario, plant, controller, history[-1], table, eig,
                          information_condition(hand, joint_plan))


def pseudo_inertias_of(history: np.ndarray) -> np.ndarray:
    """(N n, 4, 4) pseudo-inertias of a history (N, 10 n) of standard parameters."""
    from .control.natural import pseudo_inertias

    return pseudo_inertias(np.asarray(history).reshape(-1))


def plan_information(hand: Hand, plan, samples: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """(K (k, 10 nv), I_b (k, k)): the base map and the plan's time-averaged base information W_b^T W_b / N
    ((N m)^2 per base-parameter unit squared; block-diagonal by digit).

    Raises:
        InputError: `hand` is not a Hand.
    """
    from .excitation import _base_regressor_stack

    expect_type("hand", hand, Hand, "a prosthand.Hand")
    w, _ = _base_regressor_stack(hand, plan, samples)
    return base_map(hand)[0], w.T @ w / samples


def _check_rate(rate) -> float:
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not (math.isfinite(rate) and rate > 0):
        raise ConfigError("gains.information_rate", f"expected a positive rate, got {rate!r}", rate)
    return float(rate)


def information_gain(k: np.ndarray, info: np.ndarray, rate: float = DEFAULT_INFORMATION_RATE) -> np.ndarray:
    """The composite gradient law's gain Gamma^-1 = rate K^+ I_b^-1 K^+T, (10 nv, 10 nv), from
    :func:`plan_information`'s (K, I_b).

    With it the prediction term moves every base direction at about ``rate`` kappa per second on the plan
    (the plan's least-squares gain, fixed in advance) instead of rates spread over the information matrix's
    condition number. Positive semi-definite: directions that no torque reveals never move.

    Raises:
        ConfigError: A rate that is not a positive number.
    """
    k_pinv = np.linalg.pinv(k)
    gain = _check_rate(rate) * k_pinv @ np.linalg.inv(info) @ k_pinv.T
    return 0.5 * (gain + gain.T)


def information_metric(k: np.ndarray, info: np.ndarray, rate: float = DEFAULT_INFORMATION_RATE) -> np.ndarray:
    """K^T I_b K / rate, (10 nv, 10 nv): the metric whose pseudo-inverse is :func:`information_gain` (the
    quadratic part of the composite natural law's Bregman function)."""
    q = k.T @ info @ k / _check_rate(rate)
    return 0.5 * (q + q.T)


_INFORMATION: dict[str, tuple[np.ndarray, np.ndarray]] = {}


def excitation_information(hand: Hand) -> tuple[np.ndarray, np.ndarray]:
    """:func:`plan_information` of the default excitation plan of `hand` (computed once per URDF)."""
    from .excitation import excitation_plan

    key = str(Path(hand.urdf_path).resolve())
    if key not in _INFORMATION:
        _INFORMATION[key] = plan_information(hand, excitation_plan(hand))
    k, info = _INFORMATION[key]
    return k.copy(), info.copy()
