"""Microseconds per state of the hand's dynamics: the closed form (numpy) against Pinocchio.

Quantities: the inertia matrix M(q), the Christoffel Coriolis matrix C(q, v), the
Coriolis vector c = C(q, v) v, gravity G(q), inverse dynamics tau = M a + c + G,
forward dynamics a = M^-1 (tau - c - G) and the Slotine-Li regressor
Y(q, v, vr, ar) (closed form: base parameters, (n, 2n); Pinocchio: 10 standard
parameters per body, (n, 10 n)). Scopes: each digit alone and the whole hand.

Backends (``backend`` in the JSON):

* ``closed-form``: prosthand's closed form through its public API. A digit: the
  chain functions of :mod:`prosthand.dynamics.closed_form` on (N, n) states (ID
  and FD composed from them: M a + c + G, and a batched ``np.linalg.solve``). The
  hand: :class:`~prosthand.dynamics.ClosedFormHand` for one state (c as
  ``nonlinear_effects - gravity``); for N > 1 states, the chain functions of every
  digit, vectorised over the batch, assembled into (N, 14, 14) or (N, 14) arrays.
* ``pinocchio``: prosthand's :class:`~prosthand.model.Hand` (``hand`` or
  ``hand.digit(name)``) methods, one state (they check their arguments and copy).
* ``pinocchio-loop``: the bare ``pin`` calls (``crba`` (upper triangle, as
  Pinocchio gives it), ``computeCoriolisMatrix``, ``nonLinearEffects`` on a
  zero-gravity copy of the model for c, ``computeGeneralizedGravity``, ``rnea``,
  ``aba``, and two ``computeJointTorqueRegressor`` calls for the Slotine-Li regressor,
  one with gravity and one on a gravity-free copy) in a Python loop over the batch, results
  stored in a preallocated array: the fastest loop a user writes.
* ``pinocchio-parallel-1t`` / ``-2t``: ``pin.rneaInParallel`` and
  ``pin.abaInParallel`` with a ``pin.ModelPool`` on 1 and 2 threads. Pinocchio has
  parallel functions for RNEA and ABA only, so these rows exist for ID and FD only.

States are drawn once (seeded) inside the joint limits, with v, a, tau, vr, ar
standard normal. Timing (median and interquartile range, warm-up first): see
``benchmarks/_common.py``; at least 1000 calls of every single-state function and,
for batches, at least 100 timed batch calls and 1000 states.

Usage::

    python benchmarks/bench_dynamics.py [--json] [--quick]

``--json`` prints ``{"machine": {...}, "results": [{"quantity", "scope", "backend",
"batch", "us_per_state_median", "us_iqr"}]}`` on stdout (the table goes to stderr);
``--quick`` is a smoke run (batches 1 and 10, few calls: the numbers mean nothing).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from _common import emit, gravity_free, machine, machine_text, measure, table
from prosthand import Hand, load_hand
from prosthand.dynamics import ClosedFormHand, PlanarChain, planar_chains
from prosthand.dynamics import closed_form as cf

QUANTITIES = ("M", "C", "c", "G", "ID", "FD", "Y_SL")
BATCHES = (1, 10, 100, 1000)
BACKENDS = ("closed-form", "pinocchio", "pinocchio-loop", "pinocchio-parallel-1t", "pinocchio-parallel-2t")
SEED = 20110505


class States:
    """A seeded batch of N states for n joints: q inside [lower, upper], v, a, tau, vr, ar ~ N(0, 1)."""

    def __init__(self, rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray, n_states: int) -> None:
        n = lower.size
        self.q = rng.uniform(lower, upper, (n_states, n))
        self.v, self.a, self.tau, self.vr, self.ar = (rng.standard_normal((n_states, n)) for _ in range(5))

    def first(self, k: int) -> "States":
        out = object.__new__(States)
        for name in ("q", "v", "a", "tau", "vr", "ar"):
            setattr(out, name, getattr(self, name)[:k])
        return out


# ------------------------------------------------------------------------------------------------
# Closed form
# ------------------------------------------------------------------------------------------------

def _chain_quantity(chain: PlanarChain, quantity: str, s: States) -> Callable[[], np.ndarray]:
    """One digit, all N states in one vectorised call of the chain functions."""
    q, v, a, tau, vr, ar = s.q, s.v, s.a, s.tau, s.vr, s.ar
    if quantity == "M":
        return lambda: cf.mass_matrix(chain, q)
    if quantity == "C":
        return lambda: cf.coriolis_matrix(chain, q, v)
    if quantity == "c":
        return lambda: cf.coriolis_vector(chain, q, v)
    if quantity == "G":
        return lambda: cf.gravity(chain, q)
    if quantity == "ID":
        return lambda: (np.einsum("bij,bj->bi", cf.mass_matrix(chain, q), a) + cf.coriolis_vector(chain, q, v)
                        + cf.gravity(chain, q))
    if quantity == "FD":
        return lambda: np.linalg.solve(cf.mass_matrix(chain, q), (tau - cf.coriolis_vector(chain, q, v)
                                                                   - cf.gravity(chain, q))[..., None])[..., 0]
    return lambda: cf.slotine_li_regressor(chain, q, v, vr, ar)


def _closed_hand_single(closed: ClosedFormHand, quantity: str, s: States) -> Callable[[], np.ndarray]:
    """The whole hand at one state, through ClosedFormHand (all digits in one stacked kernel call)."""
    q, v, a, tau, vr, ar = s.q[0], s.v[0], s.a[0], s.tau[0], s.vr[0], s.ar[0]
    return _hand_api(closed, quantity, q, v, a, tau, vr, ar)


def _closed_hand_batch(closed: ClosedFormHand, quantity: str, s: States) -> Callable[[], np.ndarray]:
    """The whole hand at N states: each digit's chain functions over the batch, assembled."""
    nv, n_states = closed.nv, s.q.shape[0]
    parts, start = [], 0
    for chain in closed.chains.values():
        idx = np.array(chain.joint_indices)
        width = closed.per_link * chain.n
        sub = object.__new__(States)
        for name in ("q", "v", "a", "tau", "vr", "ar"):
            setattr(sub, name, getattr(s, name)[:, idx])
        parts.append((idx, np.arange(start, start + width), _chain_quantity(chain, quantity, sub)))
        start += width
    if quantity in ("M", "C"):
        def evaluate():
            out = np.zeros((n_states, nv, nv))
            for idx, _, f in parts:
                out[:, idx[:, None], idx[None, :]] = f()
            return out
    elif quantity == "Y_SL":
        def evaluate():
            out = np.zeros((n_states, nv, closed.n_parameters))
            for idx, cols, f in parts:
                out[:, idx[:, None], cols[None, :]] = f()
            return out
    else:
        def evaluate():
            out = np.empty((n_states, nv))
            for idx, _, f in parts:
                out[:, idx] = f()
            return out
    return evaluate


# ------------------------------------------------------------------------------------------------
# Pinocchio
# ------------------------------------------------------------------------------------------------

def _hand_api(backend, quantity: str, q, v, a, tau, vr, ar) -> Callable[[], np.ndarray]:
    """One state through the query methods shared by Hand and ClosedFormHand."""
    if quantity == "M":
        return lambda: backend.mass_matrix(q)
    if quantity == "C":
        return lambda: backend.coriolis_matrix(q, v)
    if quantity == "c":
        return lambda: backend.nonlinear_effects(q, v) - backend.gravity(q)
    if quantity == "G":
        return lambda: backend.gravity(q)
    if quantity == "ID":
        return lambda: backend.inverse_dynamics(q, v, a)
    if quantity == "FD":
        return lambda: backend.forward_dynamics(q, v, tau)
    return lambda: backend.slotine_li_regressor(q, v, vr, ar)


def _pin_loop(model: pin.Model, quantity: str, s: States) -> Callable[[], np.ndarray]:
    """Bare pin calls in a Python loop over the batch, results stored row by row."""
    data = model.createData()
    q, v, a, tau, vr, ar = s.q, s.v, s.a, s.tau, s.vr, s.ar
    n_states, nv = q.shape
    if quantity == "Y_SL":
        still = gravity_free(model)  # Y(q, (v + vr)/2, ar; g) - Y(q, (vr - v)/2, 0; 0)
        d_still = still.createData()
        out = np.empty((n_states, nv, 10 * nv))
        reg, zero = pin.computeJointTorqueRegressor, np.zeros(nv)

        def evaluate():
            for i in range(n_states):
                half_r = 0.5 * (vr[i] - v[i])
                out[i] = reg(model, data, q[i], v[i] + half_r, ar[i]) - reg(still, d_still, q[i], half_r, zero)
            return out
        return evaluate
    if quantity == "c":  # c = C v alone: RNEA's nonlinear effects without gravity
        model = gravity_free(model)
        data = model.createData()
    calls = {"M": lambda i: pin.crba(model, data, q[i]),
             "C": lambda i: pin.computeCoriolisMatrix(model, data, q[i], v[i]),
             "c": lambda i: pin.nonLinearEffects(model, data, q[i], v[i]),
             "G": lambda i: pin.computeGeneralizedGravity(model, data, q[i]),
             "ID": lambda i: pin.rnea(model, data, q[i], v[i], a[i]),
             "FD": lambda i: pin.aba(model, data, q[i], v[i], tau[i])}
    call = calls[quantity]
    out = np.empty((n_states, nv, nv) if quantity in ("M", "C") else (n_states, nv))

    def evaluate():
        for i in range(n_states):
            out[i] = call(i)
        return out
    return evaluate


def _pin_parallel(model: pin.Model, quantity: str, s: States, threads: int) -> Callable[[], np.ndarray]:
    """rneaInParallel / abaInParallel: states as (n, N) column-major arrays (the transposes)."""
    pool = pin.ModelPool(model, threads)
    q, v = s.q.T, s.v.T
    if quantity == "ID":
        a = s.a.T
        return lambda: pin.rneaInParallel(threads, pool, q, v, a)
    tau = s.tau.T
    return lambda: pin.abaInParallel(threads, pool, q, v, tau)


# ------------------------------------------------------------------------------------------------
# The run
# ------------------------------------------------------------------------------------------------

def cases(hand: Hand, closed: ClosedFormHand, batches: tuple[int, ...], rng: np.random.Generator):
    """(quantity, scope, backend, batch, callable) for every measurement."""
    chains = planar_chains(hand)
    scopes: list[tuple[str, Hand, PlanarChain | None, States]] = []
    for name, chain in chains.items():
        digit = hand.digit(name)
        scopes.append((name, digit, chain, States(rng, digit.lower, digit.upper, max(batches))))
    scopes.append(("hand", hand, None, States(rng, hand.lower, hand.upper, max(batches))))
    for scope, pin_hand, chain, all_states in scopes:
        for quantity in QUANTITIES:
            for n in batches:
                s = all_states.first(n)
                if chain is not None:
                    closed_call = _chain_quantity(chain, quantity, s)
                elif n == 1:
                    closed_call = _closed_hand_single(closed, quantity, s)
                else:
                    closed_call = _closed_hand_batch(closed, quantity, s)
                yield quantity, scope, "closed-form", n, closed_call
                if n == 1:
                    yield quantity, scope, "pinocchio", n, _hand_api(
                        pin_hand, quantity, s.q[0], s.v[0], s.a[0], s.tau[0], s.vr[0], s.ar[0])
                yield quantity, scope, "pinocchio-loop", n, _pin_loop(pin_hand.model, quantity, s)
                if quantity in ("ID", "FD") and n > 1:
                    for threads in (1, 2):
                        yield quantity, scope, f"pinocchio-parallel-{threads}t", n, _pin_parallel(
                            pin_hand.model, quantity, s, threads)


def check_agreement(hand: Hand, closed: ClosedFormHand, rng: np.random.Generator) -> float:
    """Largest relative difference between the closed form and Pinocchio over the benchmarked
    quantities at one random state (the regressors compared through their parameter vectors)."""
    s = States(rng, hand.lower, hand.upper, 1)
    worst = 0.0
    for quantity in QUANTITIES:
        x = _closed_hand_single(closed, quantity, s)()
        y = _hand_api(hand, quantity, s.q[0], s.v[0], s.a[0], s.tau[0], s.vr[0], s.ar[0])()
        if quantity == "Y_SL":
            x, y = x @ closed.parameters(), y @ hand.parameters()
        worst = max(worst, float(np.abs(x - y).max() / max(np.abs(y).max(), 1e-300)))
    return worst


def _cell(result: dict | None) -> str:
    if result is None:
        return ""
    return f"{result['us_per_state_median']:.3g} ({result['us_iqr']:.2g})"


def render(results: list[dict], batches: tuple[int, ...], info: dict, agreement: float) -> str:
    index = {(r["quantity"], r["scope"], r["backend"], r["batch"]): r for r in results}
    scopes = list(dict.fromkeys(r["scope"] for r in results))
    rows = []
    for scope in scopes:
        for quantity in QUANTITIES:
            for backend in BACKENDS:
                cells = [_cell(index.get((quantity, scope, backend, n))) for n in batches]
                if any(cells):
                    rows.append([scope, quantity, backend] + cells)
    header = ["scope", "quantity", "backend"] + [f"N={n}" for n in batches]
    ratio_rows = []
    for scope in scopes:
        for quantity in QUANTITIES:
            closed = index.get((quantity, scope, "closed-form", 1))
            loop = index.get((quantity, scope, "pinocchio-loop", 1))
            api = index.get((quantity, scope, "pinocchio", 1))
            big = max(batches)
            closed_n, loop_n = (index.get((quantity, scope, b, big)) for b in ("closed-form", "pinocchio-loop"))
            ratio_rows.append([scope, quantity, f"{closed['us_per_state_median'] / api['us_per_state_median']:.3g}",
                               f"{closed['us_per_state_median'] / loop['us_per_state_median']:.3g}",
                               f"{closed_n['us_per_state_median'] / loop_n['us_per_state_median']:.3g}"])
    lines = ["Dynamics: us per state, median (IQR), closed form (numpy) against Pinocchio",
             f"machine: {machine_text(info)}",
             f"closed form against Pinocchio at a random state: largest relative difference {agreement:.2g}",
             "", table(header, rows), "",
             f"Closed form time / Pinocchio time (< 1: the closed form is faster); N = {max(batches)} "
             "against the Pinocchio loop", "",
             table(["scope", "quantity", "N=1 vs Hand API", "N=1 vs bare pin", f"N={max(batches)} vs loop"],
                   ratio_rows)]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the JSON document on stdout (table on stderr)")
    parser.add_argument("--quick", action="store_true", help="smoke run: batches 1 and 10, few calls")
    args = parser.parse_args(argv)
    batches = (1, 10) if args.quick else BATCHES
    budget = {"min_states": 20, "min_samples": 5} if args.quick else {"min_states": 1000, "min_samples": 100}
    rng = np.random.default_rng(SEED)
    hand = load_hand()
    closed = ClosedFormHand(hand)
    agreement = check_agreement(hand, closed, rng)
    info = machine()
    results = []
    for quantity, scope, backend, n, call in cases(hand, closed, batches, rng):
        timing = measure(call, states_per_call=n, **budget)
        results.append({"quantity": quantity, "scope": scope, "backend": backend, "batch": n,
                        "us_per_state_median": timing.median_s * 1e6 / n, "us_iqr": timing.iqr_s * 1e6 / n})
    emit({"machine": info, "results": results}, render(results, batches, info, agreement), args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
