"""The closed loop's integrator: IMEX Runge-Kutta ARS(2,2,2), linearly implicit in the stiff feedback.

Why: the closed loop is stiff. The adaptive law's damping K_D r acts on the
distal links' tiny inertias, a pole near K_D / ZZ_3 ~ 2800 1/s, while the motion
itself is slow (Lambda = 10 1/s, a 20 s plan); explicit RK4 diverges for
dt >= 5e-4 s. The stiff part is the law's *linear* feedback,
tau = -Kq q - Kv v + (rest), which each controller declares
(``Controller.feedback_gains``). With M_n = M(q_n) frozen over a step, split

    f_I(q, v) = [ v ;  -M_n^-1 (Kv v + Kq q) ]       (implicit, linear)
    f_E(x)    = f(x) - f_I(q, v)                      (explicit: what remains)

so f_E + f_I = f exactly (the split is consistent whatever M_n is), and integrate
with Ascher, Ruuth and Spiteri's ARS(2,2,2) (Appl. Numer. Math. 25, 1997):
second order, its implicit part L-stable, its last stage the step's result.
Each step costs two evaluations of the controller and the forward dynamics,
one computeMinverse and one small linear solve; the implicit stages reduce to

    (I + h g M_n^-1 (Kv + h g Kq)) v_i = v* - h g M_n^-1 Kq q*,   q_i = q* + h g v_i.

Accuracy is measured, not assumed: ``benchmarks/bench_closed_loop.py`` and the
tests compare against a run with a 16 times smaller step (the method converges
at second order, so this reference is ~256 times more accurate).
"""

from __future__ import annotations

import math

__all__ = ["GAMMA", "DELTA", "STAGE_TIMES", "EXPLICIT", "IMPLICIT", "NAME"]

NAME = "IMEX ARS(2,2,2), linearly implicit in the law's Jacobian, adaptive step (embedded IMEX Euler estimate)"
GAMMA = 1.0 - 1.0 / math.sqrt(2.0)
DELTA = 1.0 - 1.0 / (2.0 * GAMMA)
STAGE_TIMES = (0.0, GAMMA, 1.0)
# Butcher tableaux (row i: coefficients of stages 0..i-1 for explicit, 0..i for implicit).
EXPLICIT = ((), (GAMMA,), (DELTA, 1.0 - DELTA))
IMPLICIT = ((), (0.0, GAMMA), (0.0, 1.0 - GAMMA, GAMMA))
