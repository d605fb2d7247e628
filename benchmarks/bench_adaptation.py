"""Controller step of the adaptive laws: the paper's gradient law against the natural (log-det) law and the
composite laws, on the same states.

Usage::

    python benchmarks/bench_adaptation.py [--json] [--quick]

One controller step is ``output(t, q, v, q_desired, q_dot_desired, q_ddot_desired, state)``: the regressor,
the torque and the estimate's rate (for the natural law also the 14 log-Cholesky factors, the dual
matrices and the flow carried to the factors; for the composite laws the filtered regressor). States
along the paper's plan, estimates at their initial values. The target: the natural law's step at most
1.5 times the gradient law's. The natural law's step is a compiled (numba) kernel; the row
``adaptive-natural (numpy)`` times its numpy step (the fallback without numba). The kernel is compiled on
the law's first step in each process: ``first_step_s`` is that first ``output`` call in a fresh process,
with an empty numba cache (``cold``: the compilation) and with the cache it wrote (``cached``: mostly
importing numba); ``--quick`` skips it (null). ``--json`` prints ``{"machine", "results": [{"law",
"us_per_step_median", "us_iqr", "ratio_to_gradient"}], "first_step_s": {"cold", "cached"}, "target"}`` on
stdout (the table on stderr); ``--quick`` times fewer samples (a smoke run, not a measurement).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

from _common import emit, machine, machine_text, measure, table, verdict
from prosthand import load_hand
from prosthand.control import natural
from prosthand.config import SimulateConfig
from prosthand.experiment import build_controller
from prosthand.planning import paper_plan

LAWS = ("adaptive", "adaptive-natural", "adaptive-natural (numpy)", "composite-gradient", "composite-natural")
TARGET = 1.5
FIRST_STEP = """
import time
from prosthand import load_hand
from prosthand.config import SimulateConfig
from prosthand.experiment import build_controller
from prosthand.planning import paper_plan
hand = load_hand()
law = build_controller(hand, SimulateConfig(controller="adaptive-natural"))
refs = [x[0] for x in paper_plan(hand).sample(1.0)]
start = time.perf_counter()
law.output(1.0, refs[0], refs[1], *refs, law.initial_state())
print(time.perf_counter() - start)
"""


def first_steps() -> dict[str, float]:
    """Seconds of the natural law's first step in a fresh process: empty numba cache, then the cache it wrote."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        return {kind: float(subprocess.run([sys.executable, "-c", FIRST_STEP], env=env, check=True,
                                           capture_output=True, text=True).stdout)
                for kind in ("cold", "cached")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    hand = load_hand()
    plan = paper_plan(hand)
    rng = np.random.default_rng(20110505)
    times = np.linspace(0.1, 5.0, 16)
    refs = [tuple(x[0] for x in plan.sample(t)) for t in times]
    states = [(t, ref[0] + 0.01 * rng.standard_normal(hand.nv), ref[1] + 0.05 * rng.standard_normal(hand.nv))
              for t, ref in zip(times, refs)]
    rows, results = [], []
    base = None
    for name in LAWS:
        natural.USE_COMPILED_STEP = not name.endswith("(numpy)")
        law = build_controller(hand, SimulateConfig(controller=name.split()[0]))
        s0 = law.initial_state()
        k = [0]

        def step(law=law, s0=s0, k=k):
            i = k[0] = (k[0] + 1) % len(states)
            t, q, v = states[i]
            return law.output(t, q, v, *refs[i], s0)

        timing = measure(step, min_states=200 if args.quick else 3000, min_samples=20 if args.quick else 200)
        us, iqr = 1e6 * timing.median_s, 1e6 * timing.iqr_s
        base = us if base is None else base
        results.append({"law": name, "us_per_step_median": us, "us_iqr": iqr, "ratio_to_gradient": us / base})
        rows.append([name, f"{us:.1f}", f"{iqr:.1f}", f"{us / base:.2f}"])
    natural.USE_COMPILED_STEP = True
    ratio = results[1]["ratio_to_gradient"]
    first = None if args.quick else first_steps()
    text = "\n".join([machine_text(machine()), "",
                      table(["law", "us per step (median)", "IQR", "x gradient"], rows), "",
                      f"natural law's step at most {TARGET} x the gradient law's: {ratio:.2f} x, "
                      f"{verdict(ratio <= TARGET)}",
                      "natural law's first step in a fresh process (compiles its kernel): " +
                      ("skipped (--quick)" if first is None else
                       f"{first['cold']:.2f} s with an empty numba cache, {first['cached']:.2f} s cached")])
    emit({"machine": machine(), "results": results, "first_step_s": first,
          "target": {"natural_over_gradient_max": TARGET, "natural_over_gradient": ratio}}, text, args.json)


if __name__ == "__main__":
    main()
