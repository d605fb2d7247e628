"""The plant: Pinocchio forward dynamics with the true (optionally perturbed) parameters.

The controller never sees the plant's parameters: the simulator hands it only
measurements. Perturbations scale each body's mass and rotational inertia about
its centre of mass and shift the centre of mass (in the body's frame, the rotational
inertia about it unchanged), per body or per digit, and the plant can add a disturbance torque tau_dis(t), measurement
noise and torque limits (actuator saturation at the URDF's ``effort``).

Physical ranges, checked when the options are made (:class:`~prosthand.errors.ConfigError`
naming the key): mass and inertia scales in [:data:`MIN_SCALE`, :data:`MAX_SCALE`]; centre-of-mass
shifts finite and within :data:`MAX_COM_SHIFT` m per axis (and the shifted body physically consistent);
measurement noise finite, >= 0 and at most :data:`MAX_NOISE_Q` rad, :data:`MAX_NOISE_V`
rad/s; disturbance torques finite, within :data:`MAX_DISTURBANCE` N m, its frequency
within :data:`MAX_FREQUENCY` Hz. Beyond them a run is not a model of a hand any more,
and its first consequence would be an overflow deep in the dynamics.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .._arrays import numbers
from .._reading import expect_type
from ..errors import ConfigError
from ..model import Hand

__all__ = ["Perturbation", "perturbed_hand", "Disturbance", "PlantOptions", "MIN_SCALE", "MAX_SCALE",
           "MAX_COM_SHIFT", "MAX_NOISE_Q", "MAX_NOISE_V", "MAX_DISTURBANCE", "MAX_FREQUENCY"]

Scale = float | Mapping[str, float]

MIN_SCALE, MAX_SCALE = 1e-6, 1e6
"""Range of a mass or inertia scale: a million times lighter or heavier than the URDF says is past any
modelling error (a unit mistake, grams for kilograms, is 1e3), and keeps M(q) and its inverse far from
overflow and from the round-off of the lighter bodies."""
MAX_COM_SHIFT = 1.0
"""Largest centre-of-mass shift per axis, m (a hand's links are 2 to 5 cm long: a metre is no modelling error)."""
MAX_NOISE_Q = 10.0
"""Largest position-noise standard deviation, rad (more than a turn and a half is no measurement)."""
MAX_NOISE_V = 1e4
"""Largest velocity-noise standard deviation, rad/s (the default ``max_speed``)."""
MAX_DISTURBANCE = 1e6
"""Largest |bias| or |amplitude| of the disturbance torque, N m (the paper's torques are ~1e-2 N m)."""
MAX_FREQUENCY = 1e6
"""Largest |frequency| of the disturbance, Hz (far beyond any step the integrator takes)."""


def _check_range(key: str, value, low: float, high: float, what: str) -> None:
    """Every number in `value` (a number or nested list) finite and within [low, high]."""
    a = numbers(key, value, ConfigError).ravel()
    outside = ~((a >= low) & (a <= high))  # NaN fails both comparisons
    if outside.any():
        raise ConfigError(key, f"{a[outside][0]:g} is outside [{low:g}, {high:g}] ({what})", value)


def _check_names(hand: Hand, key: str, names) -> None:
    unknown = [n for n in names if n not in hand.digits and n not in hand.body_names]
    if unknown:
        raise ConfigError(key, f"'{unknown[0]}' is neither a digit ({', '.join(hand.digits)}) nor a body "
                          f"({', '.join(hand.body_names)})", unknown[0])


def _scale_per_body(hand: Hand, key: str, scale: Scale) -> np.ndarray:
    """(nv,) factor per body from a number, or a mapping of digit or body names to numbers."""
    out = np.ones(hand.nv)
    if isinstance(scale, Mapping):
        _check_names(hand, key, scale)
        for name, value in scale.items():  # digits first, then bodies: the more specific name wins
            if name in hand.digits:
                out[list(hand.digits[name])] = numbers(f"{key}.{name}", value, ConfigError)
        for name, value in scale.items():
            if name in hand.body_names:
                out[hand.body_names.index(name)] = numbers(f"{key}.{name}", value, ConfigError)
    else:
        out[:] = numbers(key, scale, ConfigError)
    if not np.all(np.isfinite(out)) or np.any(out <= 0):
        raise ConfigError(key, f"scales must be positive finite numbers, got {scale!r}", scale)
    return out


def _shift_per_body(hand: Hand, key: str, shift: Mapping[str, tuple[float, float, float]]) -> np.ndarray:
    """(nv, 3) centre-of-mass shift per body, m, from digit or body names to (x, y, z) (a body's entry wins)."""
    out = np.zeros((hand.nv, 3))
    _check_names(hand, key, shift)
    for name in sorted(shift, key=lambda n: n in hand.body_names):  # digits first, then bodies
        rows = list(hand.digits[name]) if name in hand.digits else [hand.body_names.index(name)]
        out[rows] = numbers(f"{key}.{name}", shift[name], ConfigError)
    return out


@dataclass(frozen=True)
class Perturbation:
    """Scales applied to the true model's bodies.

    Attributes:
        mass_scale: A number, or digit/body name -> number: factor on each body's mass
            (a body's own entry wins over its digit's).
        inertia_scale: Same for the rotational inertia about the centre of mass;
            ``None`` means "as the mass" (a density change of the same shape).
        com_shift: Digit/body name -> (x, y, z): shift of the body's centre of mass, m, in the body's
            (joint) frame; the rotational inertia about the centre of mass is kept (a body's entry
            wins over its digit's). Empty: none.

    Raises:
        ConfigError: A scale that is not a number in [MIN_SCALE, MAX_SCALE] (named ``plant.mass_scale``,
            ``plant.mass_scale.<name>``, ...), a shift that is not three finite numbers within
            [-MAX_COM_SHIFT, MAX_COM_SHIFT] m (``plant.com_shift.<name>``); the names are checked
            against a hand by :func:`perturbed_hand`.
    """

    mass_scale: Scale = 1.0
    inertia_scale: Scale | None = None
    com_shift: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key in ("mass_scale", "inertia_scale"):
            scale = getattr(self, key)
            if scale is None and key == "inertia_scale":
                continue
            if isinstance(scale, Mapping):
                for name, value in scale.items():
                    if not isinstance(name, str):
                        raise ConfigError(f"plant.{key}", f"expected digit or body names, got {name!r}", name)
                    _check_range(f"plant.{key}.{name}", value, MIN_SCALE, MAX_SCALE, "a factor on the URDF's value")
            else:
                _check_range(f"plant.{key}", scale, MIN_SCALE, MAX_SCALE, "a factor on the URDF's value")
        if not isinstance(self.com_shift, Mapping):
            raise ConfigError("plant.com_shift", "expected a table of digit or body names to [x, y, z] shifts, m, "
                              f"got {self.com_shift!r}", self.com_shift)
        for name, value in self.com_shift.items():
            if not isinstance(name, str):
                raise ConfigError("plant.com_shift", f"expected digit or body names, got {name!r}", name)
            if numbers(f"plant.com_shift.{name}", value, ConfigError).shape != (3,):
                raise ConfigError(f"plant.com_shift.{name}", f"expected [x, y, z] in m, got {value!r}", value)
            _check_range(f"plant.com_shift.{name}", value, -MAX_COM_SHIFT, MAX_COM_SHIFT, "m, in the body's frame")

    @property
    def is_identity(self) -> bool:
        return self.mass_scale == 1.0 and self.inertia_scale in (None, 1.0) and not self.com_shift


def perturbed_hand(hand: Hand, perturbation: Perturbation) -> Hand:
    """A new :class:`Hand` whose bodies carry the scaled masses and inertias and the shifted centres of mass
    (same kinematics).

    Raises:
        InputError: `hand` is not a Hand or `perturbation` not a Perturbation.
        ConfigError: A scale or shift names neither a digit nor a body of `hand`, or is out of range, or a
            shifted body is not physically consistent (named ``plant.com_shift.<body>``).
    """
    expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
    expect_type("perturbation", perturbation, Perturbation, "a Perturbation")
    if perturbation.is_identity:
        return hand
    ms = _scale_per_body(hand, "plant.mass_scale", perturbation.mass_scale)
    inertia = perturbation.mass_scale if perturbation.inertia_scale is None else perturbation.inertia_scale
    js = _scale_per_body(hand, "plant.inertia_scale", inertia)
    shift = _shift_per_body(hand, "plant.com_shift", perturbation.com_shift)
    pi = []
    for k in range(hand.nv):
        body = hand.model.inertias[k + 1]
        scaled = pin.Inertia(body.mass * ms[k], np.array(body.lever) + shift[k], np.array(body.inertia) * js[k])
        pi.append(scaled.toDynamicParameters())
    pi = np.concatenate(pi)
    bad = [b for b in hand.check_parameters(pi) if not b.consistent]
    if bad:  # a shift keeps the pseudo-inertia positive, unless round-off in a far-off body says otherwise
        key = "plant.com_shift" if np.any(shift) else "plant.mass_scale"
        raise ConfigError(f"{key}.{bad[0].body}", f"the perturbed body is not physically consistent "
                          f"(pseudo-inertia eigenvalue {bad[0].min_eigenvalue:.3g})", bad[0].body)
    return hand.with_parameters(pi, check=False)  # checked just above


@dataclass(frozen=True)
class Disturbance:
    """tau_dis(t) = bias + amplitude * sin(2 pi frequency t + phase), per joint (N m, Hz, rad).

    Each field is a number (all joints) or an (nv,) sequence.
    """

    bias: float | tuple[float, ...] = 0.0
    amplitude: float | tuple[float, ...] = 0.0
    frequency: float = 0.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        for key in ("bias", "amplitude", "frequency", "phase"):
            a = numbers(f"plant.disturbance.{key}", getattr(self, key), ConfigError)
            if a.ndim > (1 if key in ("bias", "amplitude") else 0) or not np.all(np.isfinite(a)):
                raise ConfigError(f"plant.disturbance.{key}", "expected a finite number"
                                  + (" or one per joint" if key in ("bias", "amplitude") else ""), getattr(self, key))
        for key, bound, unit in (("bias", MAX_DISTURBANCE, "N m"), ("amplitude", MAX_DISTURBANCE, "N m"),
                                 ("frequency", MAX_FREQUENCY, "Hz")):
            _check_range(f"plant.disturbance.{key}", getattr(self, key), -bound, bound, unit)

    def function(self, nv: int) -> Callable[[np.ndarray], np.ndarray] | None:
        """Vectorised tau_dis: (N,) times -> (N, nv) torques, or ``None`` when identically zero."""
        vectors = []
        for key in ("bias", "amplitude"):
            a = np.asarray(getattr(self, key), dtype=float)
            if a.ndim == 1 and a.shape != (nv,):
                raise ConfigError(f"plant.disturbance.{key}", f"has {a.size} values for {nv} joints", getattr(self, key))
            vectors.append(np.broadcast_to(a, (nv,)).copy())
        bias, amp = vectors
        if not np.any(bias) and not np.any(amp):
            return None
        w, phase = 2 * np.pi * self.frequency, self.phase
        return lambda t: bias + amp * np.sin(w * np.asarray(t, dtype=float)[:, None] + phase)


@dataclass(frozen=True)
class PlantOptions:
    """What the plant adds to the rigid-body dynamics: options, not a plant (the plant is the ``Hand``
    given to ``simulate``, which takes these as ``plant_options=``; its old keyword ``plant=`` is
    deprecated).

    Attributes:
        perturbation: Mass and inertia scales of the true model.
        disturbance: Disturbance torque tau_dis(t).
        noise_q: Standard deviation of the position measurement noise, rad.
        noise_v: Standard deviation of the velocity measurement noise, rad/s. The
            noise is drawn on a fixed grid (``SimulationOptions.noise_rate``, continuous
            control) or once per control period (sampled control), from the run's
            seeded generator, and held in between.
        torque_limit: Saturate the applied torque at the URDF's ``effort`` limits.

    Raises:
        ConfigError: Noise that is not a number in [0, MAX_NOISE_Q] rad or [0, MAX_NOISE_V] rad/s, a
            torque_limit that is not a bool, or fields of the wrong types.
    """

    perturbation: Perturbation = field(default_factory=Perturbation)
    disturbance: Disturbance = field(default_factory=Disturbance)
    noise_q: float = 0.0
    noise_v: float = 0.0
    torque_limit: bool = False

    def __post_init__(self) -> None:
        expect_type("plant.perturbation", self.perturbation, Perturbation, "a Perturbation", ConfigError)
        expect_type("plant.disturbance", self.disturbance, Disturbance, "a Disturbance", ConfigError)
        for key, bound, unit in (("noise_q", MAX_NOISE_Q, "rad"), ("noise_v", MAX_NOISE_V, "rad/s")):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"plant.{key}", f"expected a number, got {value!r}", value)
            _check_range(f"plant.{key}", value, 0.0, bound, f"a standard deviation, {unit}")
        if not isinstance(self.torque_limit, bool):
            raise ConfigError("plant.torque_limit", "expected true or false", self.torque_limit)
