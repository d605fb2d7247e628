"""What a sweep varies: the sweep TOML, its distributions, and one trial's full simulate configuration.

A sweep file (every key optional, unknown keys are errors)::

    scenario = "paper"                 # the paper's plan (the only scenario so far)
    trials = 1000                      # --trials overrides
    seed = 0                           # --seed overrides
    controller = "adaptive"            # a name prosthand.config accepts, or a list drawn uniformly
    params = ["standard", "base"]      # the same
    base = "simulate.toml"             # the simulate configuration underneath: a file (relative to this
                                       # one) or a table of its keys, e.g. [base.simulation] duration = 1.5

    [mass_scale]                       # factor on each body's mass
    each_body = {dist = "uniform", low = 0.5, high = 2.0}     # one draw per body
    # all_bodies = {dist = "log-uniform", low = 0.5, high = 2.0}   # one draw for the whole hand
    # thumb = {dist = "normal", mean = 1.0, std = 0.2, low = 0.5, high = 1.5}   # per digit
    # index_distal = 1.5                                      # per body: a number is fixed
    [inertia_scale]                    # the same keys; left out: each body's inertia follows its mass
    [com_shift]                        # m, body frame: a distribution drawn for each of x, y, z, or a
    # index_distal = [0.0, {dist = "uniform", low = -0.002, high = 0.002}, 0.0]   # list of three
    [gains]                            # Lambda, KD, Gamma_inv, Kp, Kv: a distribution or a number each
    [noise]                            # q (rad), v (rad/s): standard deviations of the measurement noise
    [disturbance]                      # bias, amplitude (N m), frequency (Hz), phase (rad)

Distributions: ``{dist = "uniform", low, high}``, ``{dist = "log-uniform", low, high}`` (low > 0),
``{dist = "normal", mean, std, low, high}`` (the normal truncated to [low, high], drawn by its inverse
CDF), ``{dist = "fixed", value}`` or a bare number. A more specific name wins: a body's entry over its
digit's, a digit's over ``each_body`` / ``all_bodies``.

A trial is a pure function of (sweep seed, trial id): each sampled factor is drawn from its own
generator, ``numpy.random.SeedSequence([seed, trial_id, crc32(factor name)])``, so that adding a
factor to a sweep does not change the draws of the others, and the trial's noise seed likewise.
:meth:`SweepSpec.trial` maps the draws onto the base configuration: a full
:class:`~prosthand.config.SimulateConfig`, exactly what ``prosthand simulate --config`` would run.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.special import ndtr, ndtri

from .. import config as config_module
from .._reading import read_regular
from ..config import SimulateConfig, from_dict, load_config
from ..errors import ConfigError
from ..model import Hand
from ..simulation.plant import MAX_COM_SHIFT, MAX_SCALE, MIN_SCALE, _scale_per_body

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["Distribution", "SweepSpec", "Trial", "load_sweep", "SCENARIOS", "DISTRIBUTIONS", "MAX_TRIALS"]

SCENARIOS = ("paper",)
_PLANNED_SCENARIOS = ("grasp", "identification")  # the scenarios of other issues, refused until they exist
DISTRIBUTIONS = ("uniform", "log-uniform", "normal", "fixed")
MAX_TRIALS = 10_000_000
"""Most trials in one sweep (its table's trial ids are kept as a bit mask: 10 MB)."""
_TOP_KEYS = ("scenario", "trials", "seed", "controller", "params", "base", "mass_scale", "inertia_scale",
             "com_shift", "gains", "noise", "disturbance")
_GAINS = ("Lambda", "KD", "Gamma_inv", "Kp", "Kv")
_NOISE = ("q", "v")
_DISTURBANCE = ("bias", "amplitude", "frequency", "phase")
_WHOLE = ("each_body", "all_bodies")
_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class Distribution:
    """One sampled number: ``kind`` is one of :data:`DISTRIBUTIONS`; the bounds in the quantity's unit.

    Attributes:
        kind: "uniform", "log-uniform", "normal" (truncated to [low, high]) or "fixed".
        low, high: Bounds (for "fixed" both are the value). mean, std: The normal's.
    """

    kind: str
    low: float
    high: float
    mean: float = 0.0
    std: float = 0.0

    @classmethod
    def parse(cls, key: str, data: Any, bounds: tuple[float, float], what: str) -> "Distribution":
        """A distribution from its TOML form (a number, or a table with ``dist``), its support within `bounds`.

        Raises:
            ConfigError: An unknown ``dist`` or key, a missing or non-finite number, low > high, a std <= 0,
                or a support outside `bounds` (e.g. a negative factor), named by `key`.
        """
        if not isinstance(data, Mapping):
            value = _finite(key, data)
            _within(key, "value", value, bounds, what)
            return cls("fixed", value, value)
        kind = data.get("dist")
        if kind not in DISTRIBUTIONS:
            raise ConfigError(f"{key}.dist", f"expected one of {', '.join(DISTRIBUTIONS)}, got {kind!r}", kind)
        allowed = {"uniform": ("low", "high"), "log-uniform": ("low", "high"), "normal": ("mean", "std", "low", "high"),
                   "fixed": ("value",)}[kind]
        extra = [k for k in data if k not in ("dist", *allowed)]
        missing = [k for k in allowed if k not in data]
        if extra or missing:
            raise ConfigError(f"{key}.{(extra or missing)[0]}", f"{'unknown' if extra else 'missing'} key: a {kind} "
                              f"distribution takes {', '.join(allowed)}", data)
        values = {k: _finite(f"{key}.{k}", data[k]) for k in allowed}
        if kind == "fixed":
            _within(key, "value", values["value"], bounds, what)
            return cls("fixed", values["value"], values["value"])
        low, high = values["low"], values["high"]
        if low > high:
            raise ConfigError(key, f"low = {low:g} is above high = {high:g}", data)
        _within(key, "low", low, bounds, what)
        _within(key, "high", high, bounds, what)
        if kind == "log-uniform" and low <= 0:
            raise ConfigError(f"{key}.low", f"a log-uniform distribution needs low > 0, got {low:g}", low)
        if kind == "normal":
            if values["std"] <= 0:
                raise ConfigError(f"{key}.std", f"expected a standard deviation > 0, got {values['std']:g}", data)
            return cls("normal", low, high, values["mean"], values["std"])
        return cls(kind, low, high)

    def draw(self, rng: np.random.Generator) -> float:
        """One sample (a fixed value consumes no random number)."""
        if self.kind == "fixed":
            return self.low
        u = float(rng.random())
        if self.kind == "uniform":
            return self.low + (self.high - self.low) * u
        if self.kind == "log-uniform":
            return float(math.exp(math.log(self.low) + (math.log(self.high) - math.log(self.low)) * u))
        a, b = ndtr((self.low - self.mean) / self.std), ndtr((self.high - self.mean) / self.std)
        x = self.mean + self.std * float(ndtri(a + (b - a) * u))
        return min(max(x, self.low), self.high)  # the inverse CDF's round-off at the bounds

    def to_dict(self) -> dict[str, Any]:
        """The TOML form (what :meth:`parse` reads back)."""
        if self.kind == "fixed":
            return {"dist": "fixed", "value": self.low}
        if self.kind == "normal":
            return {"dist": "normal", "mean": self.mean, "std": self.std, "low": self.low, "high": self.high}
        return {"dist": self.kind, "low": self.low, "high": self.high}


def _finite(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(key, f"expected a finite number, got {value!r}", value)
    return float(value)


def _within(key: str, name: str, value: float, bounds: tuple[float, float], what: str) -> None:
    if not bounds[0] <= value <= bounds[1]:
        raise ConfigError(key, f"{name} = {value:g} is outside [{bounds[0]:g}, {bounds[1]:g}] ({what})", value)


@dataclass(frozen=True)
class Trial:
    """One trial of a sweep.

    Attributes:
        trial_id: Its index, 0 <= trial_id < trials. seed: The noise seed of its simulation.
        factors: Column name -> sampled value (floats; controller and params as text).
        config: The full simulate configuration it runs.
    """

    trial_id: int
    seed: int
    factors: dict[str, Any]
    config: SimulateConfig


_FACTOR_BOUNDS = {"mass_scale": (MIN_SCALE, MAX_SCALE), "inertia_scale": (MIN_SCALE, MAX_SCALE),
                  "com_shift": (-MAX_COM_SHIFT, MAX_COM_SHIFT)}
_FACTOR_WHAT = {"mass_scale": "a factor on the URDF's mass: positive", "inertia_scale":
                "a factor on the URDF's inertia: positive", "com_shift": "m, in the body's frame"}


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: what varies (distributions per name), the base configuration, trials and seed.

    Build with :func:`load_sweep` or :meth:`from_dict`; :meth:`check` against a hand (body and digit
    names) before running; :meth:`trial` gives a trial's configuration.

    Attributes:
        data: The normalised TOML form (distributions as tables, ``base`` as the configuration's
            ``to_dict()``): what a sweep folder stores, and :meth:`from_dict` reads back.
        base: The :class:`SimulateConfig` underneath. trials: Number of trials. seed: The sweep's seed.
    """

    data: dict[str, Any]
    base: SimulateConfig
    trials: int
    seed: int

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "<dict>", folder: Path | None = None,
                  trials: int | None = None, seed: int | None = None) -> "SweepSpec":
        """A sweep from TOML-shaped data (`trials`, `seed`: overrides; `folder`: where ``base = "FILE"`` is).

        Raises:
            ConfigError: An unknown key, a bad distribution, scenario, controller, params or count.
        """
        if not isinstance(data, Mapping):
            raise ConfigError(source, f"expected a table of settings, got {type(data).__name__}", data)
        unknown = [k for k in data if k not in _TOP_KEYS]
        if unknown:
            raise ConfigError(unknown[0], f"unknown key of a sweep; expected one of {', '.join(_TOP_KEYS)}", unknown[0])
        scenario = data.get("scenario", "paper")
        if scenario not in SCENARIOS:
            soon = " (it does not exist yet: it comes with its own issue)" if scenario in _PLANNED_SCENARIOS else ""
            raise ConfigError("scenario", f"{scenario!r} is not a sweep scenario{soon}; expected one of "
                              f"{', '.join(SCENARIOS)}", scenario)
        trials = _count("trials", data.get("trials", 1000) if trials is None else trials, 1, MAX_TRIALS)
        seed = _count("seed", data.get("seed", 0) if seed is None else seed, 0, 2**63 - 1)
        base = _base(data.get("base", {}), folder)
        out: dict[str, Any] = {"scenario": scenario}
        for key in ("controller", "params"):
            if key in data:
                out[key] = _choices(key, data[key], base)
        for key in ("mass_scale", "inertia_scale", "com_shift"):
            if key in data:
                out[key] = _bodies(key, data[key])
        for key, names, bounds, what in (("gains", _GAINS, (0.0, math.inf), "a gain: positive"),
                                         ("noise", _NOISE, (0.0, math.inf), "a standard deviation: >= 0"),
                                         ("disturbance", _DISTURBANCE, (-math.inf, math.inf), "")):
            if key in data:
                out[key] = {name: Distribution.parse(f"{key}.{name}", value, bounds, what).to_dict()
                            for name, value in _table(key, data[key], names).items()}
        if "gains" in out:
            bad = [n for n, d in out["gains"].items() if d.get("low", d.get("value")) <= 0]
            if bad:
                raise ConfigError(f"gains.{bad[0]}", "a gain must be positive (its lower bound is 0)", out["gains"][bad[0]])
        out["base"] = base.to_dict()
        return cls(out, base, trials, seed)

    # checks against a hand --------------------------------------------------------------------------------
    def check(self, hand: Hand) -> None:
        """Check every body and digit name against `hand`, and the first trial's configuration.

        Raises:
            ConfigError: A name that is neither a digit nor a body of `hand` (listing them), or a base
                configuration that does not run on it.
        """
        for key in ("mass_scale", "inertia_scale", "com_shift"):
            for name in self.data.get(key, {}):
                if name not in _WHOLE and name not in hand.digits and name not in hand.body_names:
                    raise ConfigError(f"{key}.{name}", f"'{name}' is neither each_body, all_bodies, a digit "
                                      f"({', '.join(hand.digits)}) nor a body ({', '.join(hand.body_names)}) "
                                      f"of {hand.urdf_path}", name)
        from ..experiment import assemble

        assemble(hand, self.trial(hand, 0).config)

    # the trials -------------------------------------------------------------------------------------------
    def columns(self, hand: Hand) -> list[tuple[str, str]]:
        """The sampled factors' columns, in order: (name, "float" or "string") (those of any trial)."""
        return [(name, "string" if isinstance(value, str) else "float")
                for name, value in self.trial(hand, 0).factors.items()]

    def trial(self, hand: Hand, trial_id: int) -> Trial:
        """Trial `trial_id`'s draws and its full configuration (a pure function of seed and id).

        Raises:
            ConfigError: `trial_id` outside [0, trials); a drawn configuration out of range.
        """
        if isinstance(trial_id, bool) or not isinstance(trial_id, (int, np.integer)) or \
                not 0 <= trial_id < self.trials:
            raise ConfigError("trial", f"expected a trial id in [0, {self.trials}), got {trial_id!r}", trial_id)
        trial_id = int(trial_id)

        def draw(name: str, dist: Mapping[str, Any]) -> float:
            parsed = Distribution.parse(name, dist, (-math.inf, math.inf), "")
            return parsed.draw(_generator(self.seed, trial_id, name))

        factors: dict[str, Any] = {}
        chosen = {}
        for key in ("controller", "params"):
            value = self.data.get(key)
            if isinstance(value, list):
                chosen[key] = value[int(_generator(self.seed, trial_id, key).integers(len(value)))]
                factors[key] = chosen[key]
            elif value is not None:
                chosen[key] = value
        per_body: dict[str, dict[str, Any]] = {}
        for key in ("mass_scale", "inertia_scale", "com_shift"):
            table = self.data.get(key)
            if table is None:
                continue
            values: dict[str, Any] = {}
            covered = {b for n in table if n not in _WHOLE
                       for b in ([hand.body_names[i] for i in hand.digits[n]] if n in hand.digits else [n])}
            # general entries first, then digits, then bodies: the more specific name wins
            for name in sorted(table, key=lambda n: (n not in _WHOLE, n in hand.body_names)):
                targets = hand.body_names if name in _WHOLE else \
                    [hand.body_names[i] for i in hand.digits[name]] if name in hand.digits else [name]
                if key == "com_shift":
                    dists = table[name] if isinstance(table[name], list) else [table[name]] * 3
                    for target in (targets if name == "each_body" else [targets[0]]):
                        label = target if name == "each_body" else name
                        xyz = [draw(f"{key}.{label}.{axis}", d) for axis, d in zip(_AXES, dists)]
                        if name != "each_body" or target not in covered:
                            factors.update({f"{key}.{label}.{axis}": x for axis, x in zip(_AXES, xyz)})
                        for t in (targets if name != "each_body" else [target]):
                            values[t] = tuple(xyz)
                elif name == "each_body":
                    for target in targets:
                        values[target] = draw(f"{key}.{target}", table[name])
                        if table[name].get("dist") != "fixed" and target not in covered:
                            factors[f"{key}.{target}"] = values[target]
                else:
                    x = draw(f"{key}.{name}", table[name])
                    factors[f"{key}.{name}"] = x
                    values.update(dict.fromkeys(targets, x))
            per_body[key] = values
        scalars: dict[str, dict[str, float]] = {}
        for key in ("gains", "noise", "disturbance"):
            scalars[key] = {name: draw(f"{key}.{name}", d) for name, d in self.data.get(key, {}).items()}
            factors.update({f"{key}.{name}": x for name, x in scalars[key].items()})
        seed = int(np.random.SeedSequence([self.seed, trial_id]).generate_state(1, np.uint32)[0])
        config = self._config(hand, chosen, per_body, scalars, seed)
        return Trial(trial_id, seed, factors, config)

    def _config(self, hand: Hand, chosen: dict[str, str], per_body: dict[str, dict[str, Any]],
                scalars: dict[str, dict[str, float]], seed: int) -> SimulateConfig:
        """The base configuration with a trial's draws put in (checked as a simulate file would be).

        A drawn body's factor replaces the base's for that body; the others keep the base's (an
        inertia factor drawn for some bodies only leaves the others' inertia as the base has it,
        following the mass when the base says "mass").
        """
        base = self.base.to_dict()
        base.update(chosen)
        plant = base["plant"]
        resolved = {}
        for key in ("mass_scale", "inertia_scale"):  # the base's factor of every body, before the draws
            scale = plant[key]
            if key == "inertia_scale" and scale == "mass":
                resolved[key] = dict(resolved["mass_scale"]) if "inertia_scale" in per_body else None
            else:
                resolved[key] = dict(zip(hand.body_names, _scale_per_body(hand, f"plant.{key}", scale).tolist()))
            if key in per_body:
                resolved[key].update(per_body[key])
                plant[key] = resolved[key]
        if "com_shift" in per_body:
            plant["com_shift"] = {**plant["com_shift"], **{k: list(v) for k, v in per_body["com_shift"].items()}}
        base["gains"].update(scalars.get("gains", {}))
        plant.update({f"noise_{k}": x for k, x in scalars.get("noise", {}).items()})
        plant["disturbance"].update(scalars.get("disturbance", {}))
        base["simulation"]["seed"] = seed
        return _from_config_dict(base)

    @property
    def identity(self) -> dict[str, Any]:
        """What makes two sweeps the same: the normalised spec, trials and seed (plain data)."""
        return {"spec": self.data, "trials": self.trials, "seed": self.seed}

    @property
    def identity_hash(self) -> str:
        """SHA-256 of :attr:`identity`'s canonical JSON."""
        return hashlib.sha256(json.dumps(self.identity, sort_keys=True).encode()).hexdigest()


def _from_config_dict(data: dict[str, Any]) -> SimulateConfig:
    """A SimulateConfig from ``to_dict()``-shaped data (unset keys dropped: TOML has no null)."""
    def strip(x: Any) -> Any:
        if isinstance(x, Mapping):
            return {k: strip(v) for k, v in x.items() if v is not None}
        return x

    return from_dict(strip(data), source="sweep trial")


def _generator(seed: int, trial_id: int, name: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, trial_id, zlib.crc32(name.encode())]))


def _count(key: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ConfigError(key, f"expected an integer in [{low}, {high}], got {value!r}", value)
    return int(value)


def _table(key: str, data: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ConfigError(key, f"expected a table, got {type(data).__name__}", data)
    unknown = [k for k in data if k not in allowed]
    if unknown:
        raise ConfigError(f"{key}.{unknown[0]}", f"unknown key; expected one of {', '.join(allowed)}", unknown[0])
    return dict(data)


def _choices(key: str, value: Any, base: SimulateConfig) -> Any:
    """A name, or a non-empty list of distinct names, each one that prosthand.config accepts for `key`."""
    names = value if isinstance(value, list) else [value]
    if not names or any(not isinstance(n, str) for n in names) or len(set(names)) != len(names):
        raise ConfigError(key, f"expected a name or a list of distinct names, got {value!r}", value)
    for name in names:
        try:
            replace(base, **{key: name})
        except ConfigError as exc:
            raise ConfigError(key, f"{name!r}: {exc}", name) from None
    return list(names) if isinstance(value, list) else value


def _bodies(key: str, data: Any) -> dict[str, Any]:
    """A per-body table: names -> distributions (com_shift: a distribution or [x, y, z] of them)."""
    if not isinstance(data, Mapping):
        raise ConfigError(key, f"expected a table of body or digit names (or each_body / all_bodies), got "
                          f"{type(data).__name__}", data)
    if all(name in data for name in _WHOLE):
        raise ConfigError(key, "each_body and all_bodies both set every body: give one of them", data)
    bounds, what = _FACTOR_BOUNDS[key], _FACTOR_WHAT[key]
    out = {}
    for name, value in data.items():
        if key == "com_shift" and isinstance(value, list):
            if len(value) != 3:
                raise ConfigError(f"{key}.{name}", f"expected [x, y, z] (three distributions or numbers), got {value!r}",
                                  value)
            out[name] = [Distribution.parse(f"{key}.{name}.{a}", v, bounds, what).to_dict() for a, v in zip(_AXES, value)]
        else:
            out[name] = Distribution.parse(f"{key}.{name}", value, bounds, what).to_dict()
    return out


def _base(value: Any, folder: Path | None) -> SimulateConfig:
    if isinstance(value, str):
        path = Path(value) if Path(value).is_absolute() or folder is None else folder / value
        return load_config(path)
    if isinstance(value, Mapping):
        return from_dict(value, source="base")
    raise ConfigError("base", f"expected a simulate configuration file or a table of its keys, got {value!r}", value)


def load_sweep(path: str | Path | None, *, trials: int | None = None, seed: int | None = None) -> SweepSpec:
    """Read a sweep TOML file (``None``: the default sweep, masses and inertias x U(0.5, 2) per body).

    Args:
        path: The file. trials, seed: Overrides of its ``trials`` and ``seed`` (the command line's).

    Raises:
        ConfigError: Unreadable, not TOML, an unknown key or a bad value (named by key).
    """
    if path is None:
        return SweepSpec.from_dict(DEFAULT_SWEEP, source="the default sweep", trials=trials, seed=seed)

    def bad(message: str) -> ConfigError:
        return ConfigError(str(path), message, str(path))

    raw = read_regular(path, config_module.MAX_CONFIG_BYTES, bad, what="sweep configurations")
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise bad(f"cannot read the sweep ({exc})") from None
    return SweepSpec.from_dict(data, source=str(path), folder=Path(path).resolve().parent, trials=trials, seed=seed)


DEFAULT_SWEEP: dict[str, Any] = {"mass_scale": {"each_body": {"dist": "uniform", "low": 0.5, "high": 2.0}}}
"""The sweep without a file: the paper's scenario, adaptive law, standard parameters, every body's mass
(and with it its inertia) times its own factor from U(0.5, 2)."""
