"""An exciting plan for identification: joint-space multi-sines (Fourier series) within the joint limits.

The paper's plan moves each digit once, slowly, from one pose to another: the base parameters
are barely excited (its information matrix is ill-conditioned by many orders of magnitude), so
no law can learn them from it. :func:`excitation_plan` gives every joint a sum of sines at the
harmonics of a fundamental frequency,

    q_j(t) = c_j + w(t) sum_k a_jk sin(2 pi k f0 (t - t0) + phi_jk),

centred in the joint's range, with amplitudes scaled so that the motion uses a fraction
`margin` of the half-range (checked with :meth:`JointPlan.limit_report`), and a quintic window
w(t) that starts and ends the plan at rest at the centre. Among seeded random phase sets it keeps
the one whose stacked base regressor (the information matrix of the identifiable parameters) is
best conditioned.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ._arrays import vector
from ._reading import expect_type
from .errors import ConfigError
from .model import Hand
from .planning import JointPlan

__all__ = ["MultiSinePlan", "excitation_plan", "information_condition", "DEFAULT_DURATION"]

DEFAULT_DURATION = 30.0
"""s, the default excitation plan's length."""


def _window(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic smoothstep 10x^3 - 15x^4 + 6x^5 on [0, 1] and its first two derivatives in x (clipped outside)."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x * x), 30 * x * x * (1 - x) ** 2, 60 * x * (1 - x) * (1 - 2 * x)


class MultiSinePlan(JointPlan):
    """q_j(t) = c_j + w(t) sum_k a_jk sin(2 pi f_k (t - t0) + phi_jk) (module docstring).

    Args:
        joint_names: The joints, in the order of the columns. center: (nq,) c, rad.
        amplitudes, phases: (nq, K) a (rad) and phi (rad). frequencies: (K,) f_k, Hz.
        t0, tf: Start and end, s. ramp: Length of the window's rise and fall, s (<= (tf - t0) / 2).
    """

    def __init__(self, joint_names: Sequence[str], center, amplitudes, phases, frequencies, t0: float,
                 tf: float, ramp: float) -> None:
        self.joint_names = list(joint_names)
        n = len(self.joint_names)
        self.center = vector("center", center, n)
        self.frequencies = np.asarray(frequencies, dtype=float).reshape(-1)
        k = self.frequencies.size
        self.amplitudes = np.asarray(amplitudes, dtype=float).reshape(n, k)
        self.phases = np.asarray(phases, dtype=float).reshape(n, k)
        if not (math.isfinite(t0) and math.isfinite(tf) and tf > t0):
            raise ConfigError("plan.tf", f"expected t0 < tf, got t0 = {t0!r}, tf = {tf!r}", tf)
        if not 0 < ramp <= 0.5 * (tf - t0):
            raise ConfigError("plan.ramp", f"expected a ramp in (0, {(tf - t0) / 2:g}] s, got {ramp!r}", ramp)
        self.t0, self.tf, self.ramp = float(t0), float(tf), float(ramp)

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        tau = np.clip(t, self.t0, self.tf) - self.t0
        inside = ((t >= self.t0) & (t <= self.tf)).astype(float)[:, None]
        omega = 2 * math.pi * self.frequencies
        arg = tau[:, None, None] * omega[None, None, :] + self.phases[None]
        f = np.sum(self.amplitudes * np.sin(arg), axis=2)
        df = np.sum(self.amplitudes * omega * np.cos(arg), axis=2)
        ddf = -np.sum(self.amplitudes * omega**2 * np.sin(arg), axis=2)
        up, dup, ddup = _window(tau / self.ramp)
        down, ddown, dddown = _window((self.tf - self.t0 - tau) / self.ramp)
        w = up * down
        dw = dup * down / self.ramp - up * ddown / self.ramp
        ddw = ddup * down / self.ramp**2 - 2 * dup * ddown / self.ramp**2 + up * dddown / self.ramp**2
        w, dw, ddw = w[:, None], dw[:, None], ddw[:, None]
        q = self.center + w * f
        return q, (dw * f + w * df) * inside, (ddw * f + 2 * dw * df + w * ddf) * inside


def _base_regressor_stack(hand: Hand, plan: JointPlan, samples: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """The stacked base regressor of the plan on `samples` times, (samples nv, k), and each digit's rows and
    columns (base parameters), from the structural base map K (W_std = W_base K)."""
    from .identification import base_map

    k, _, digits = base_map(hand)
    k_pinv = np.linalg.pinv(k)
    t = np.linspace(plan.t0, plan.tf, samples)
    q, v, a = plan.sample(t)
    rows = np.vstack([hand.regressor(qi, vi, ai) for qi, vi, ai in zip(q, v, a)]) @ k_pinv
    columns = [np.array([i for i, d in enumerate(digits) if d == name]) for name in hand.digits]
    return rows, columns


def information_condition(hand: Hand, plan: JointPlan, samples: int = 400) -> dict[str, float]:
    """cond(W^T W) of the plan's stacked base regressor W (the information matrix of the base parameters).

    Digits are dynamically decoupled, so the hand's information matrix is block-diagonal by digit:
    the returned mapping has each digit's condition number and ``"hand"`` for the whole (which
    mixes the digits' scales). Parameters that are identically zero in the regressor (the lateral
    first moments of a digit whose plan never leaves its plane: none on a planar chain) count as
    unexcited (cond = inf).

    Raises:
        InputError: `hand` is not a Hand.
    """
    expect_type("hand", hand, Hand, "a prosthand.Hand")
    w, columns = _base_regressor_stack(hand, plan, samples)
    out = {}
    for name, cols in zip(hand.digits, columns):
        out[name] = float(np.linalg.cond(w[:, cols].T @ w[:, cols]))
    out["hand"] = float(np.linalg.cond(w.T @ w))
    return out


def excitation_plan(hand: Hand, duration: float = DEFAULT_DURATION, *, fundamental: float = 0.2,
                    harmonics: int = 5, margin: float = 0.8, ramp: float | None = None, t0: float = 0.0,
                    candidates: int = 8, seed: int = 0) -> MultiSinePlan:
    """A multi-sine plan (module docstring) for `hand`, inside its joint limits.

    Args:
        duration: Plan length, s. fundamental: f0, Hz. harmonics: K (frequencies k f0, k = 1..K).
        margin: Fraction of each joint's half-range the motion may use, in (0, 1].
        ramp: Window rise and fall, s (default: 1 s, or a quarter of a shorter plan). t0: Start, s.
        candidates: Seeded random phase sets tried; the best conditioned (worst digit) is kept.
        seed: Seed of the phases.

    Raises:
        InputError: `hand` is not a Hand.
        ConfigError: A margin outside (0, 1], a non-positive duration, frequency or count, or a plan that
            would leave the joint limits anyway (the joint and excess named).
    """
    expect_type("hand", hand, Hand, "a prosthand.Hand")
    if ramp is None and isinstance(duration, (int, float)) and not isinstance(duration, bool):
        ramp = min(1.0, 0.25 * duration)
    for key, value in (("duration", duration), ("fundamental", fundamental), ("ramp", ramp)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise ConfigError(f"excitation.{key}", f"expected a positive number, got {value!r}", value)
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0 < margin <= 1:
        raise ConfigError("excitation.margin", f"{margin!r} would leave the joint limits; expected a fraction of the "
                          "half-range in (0, 1]", margin)
    for key, value in (("harmonics", harmonics), ("candidates", candidates)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"excitation.{key}", f"expected an integer >= 1, got {value!r}", value)
    lo, hi = hand.lower, hand.upper
    center, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    freqs = fundamental * np.arange(1, harmonics + 1)
    rng = np.random.default_rng(seed)
    grid = np.linspace(0.0, duration, 2001)
    best, best_cond = None, math.inf
    for _ in range(candidates):
        phases = rng.uniform(0, 2 * math.pi, (hand.nv, harmonics))
        shape = np.ones((hand.nv, harmonics)) / np.arange(1, harmonics + 1)  # a_k ~ 1/k: accelerations balanced
        raw = MultiSinePlan(hand.joint_names, center, shape, phases, freqs, t0, t0 + duration, ramp)
        peak = np.abs(raw.sample(t0 + grid)[0] - center).max(axis=0)
        plan = MultiSinePlan(hand.joint_names, center, shape * (margin * half / peak)[:, None], phases, freqs,
                             t0, t0 + duration, ramp)
        cond = max(v for k, v in information_condition(hand, plan, 100).items() if k != "hand")
        if cond < best_cond:
            best, best_cond = plan, cond
    violations = best.limit_report(hand)
    if violations:
        raise ConfigError("excitation.margin", f"the excitation plan leaves the joint limits: {violations[0]}", margin)
    return best
