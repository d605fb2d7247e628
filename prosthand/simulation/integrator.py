"""The closed loop's integrator: IMEX Runge-Kutta ARS(2,2,2), linearly implicit in the law's stiff part.

Why: the closed loop is stiff. The adaptive law's damping K_D r acts on the
distal links' tiny inertias (a pole near K_D / ZZ_3 ~ 2800 1/s), its model term
M_hat(q) (q_ddot_desired + Lambda e_dot) is a velocity feedback Lambda M_hat whose
estimated inertias grow to hundreds of times the true ones (the fastest pole
reaches ~ -14600 1/s on the paper's scenario), and the adaptation loop itself,
at a rate Gamma^-1 |Y|^2 / K_D, is stiff while the errors are large. The motion
is slow (Lambda = 10 1/s, a 20 s plan); explicit RK4 diverges for dt >= 5e-4 s.

How: each controller returns its torque and state derivative with their linear
part (``Controller.linearize``): tau ~ Tq q + Tv v + Ts s, s_dot ~ Sq q + Sv v
(for the adaptive law, Tq and Tv by digit-parallel finite differences, Ts = Y,
Sq, Sv = -Gamma^-1 Y^T (Lambda, 1)). With M_n = M(q_n)^-1 frozen over a step,
d = x - x_n the deviation from the step's start and dd = d - x_d'(t_n) (t - t_n)
the deviation in tracking-error coordinates, to first order (x_d = (q_desired, q_dot_desired),
the reference), split

    f_I(x, t) = [ v ;  M_n^-1 (Tq ddq + Tv ddv + Ts ds) ;  Sq ddq + Sv ddv ]   (implicit, affine)
    f_E(x, t) = f(x, t) - f_I(x, t)                                          (explicit: what remains)

so f_E + f_I = f exactly (the split is consistent whatever the frozen matrices
are; only stability and accuracy depend on them), f_E(x_n, t_n) is the whole
right-hand side, and integrate with Ascher, Ruuth and Spiteri's ARS(2,2,2) (Appl.
Numer. Math. 25, 1997): second order, its implicit part L-stable, its last stage
the step's result. The feedback moving with the reference matters: with the
reference's motion left in f_E (d instead of dd), the stiff loop's forcing lags
the stages by O(h) and the state sits off the slow manifold (twice the steps for
the same accuracy). Each step costs two evaluations of the law and of the
forward dynamics, one computeMinverse and one small linear solve. Steps are
adaptive: the embedded IMEX Euler solution (explicit at t, implicit at t + h)
gives an O(h^2) estimate, its velocity part filtered twice through the stage
solve (Shampine's device) so that damped stiff components do not shrink the
step.

Accuracy is measured, not assumed: the tests prove second-order convergence on
fixed steps and compare the default tolerance with much tighter runs;
``benchmarks/bench_closed_loop.py`` reports the deviation from a converged run.
"""

from __future__ import annotations

import math

__all__ = ["GAMMA", "DELTA", "NAME"]

NAME = "IMEX ARS(2,2,2), linearly implicit in the law's Jacobian, adaptive step (embedded IMEX Euler estimate)"
# ARS(2,2,2): implicit tableau [[0, 0, 0], [0, g, 0], [0, 1 - g, g]], explicit [[0, 0, 0], [g, 0, 0],
# [d, 1 - d, 0]], stage times (0, g, 1); both methods' weights are their last rows.
GAMMA = 1.0 - 1.0 / math.sqrt(2.0)
DELTA = 1.0 - 1.0 / (2.0 * GAMMA)
