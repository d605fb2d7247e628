"""The closed loop as an ordinary differential equation: its right-hand side and Jacobian, for any integrator.

With x = [q, v, s] (joint angles, rad; speeds, rad/s; the controller's internal state),
``ClosedLoop`` is what :func:`~prosthand.simulation.simulate` integrates under continuous
control without measurement noise::

    dq/dt = v
    dv/dt = FD(q, v, sat(tau) + tau_dis(t))            (Pinocchio's ABA on the plant)
    ds/dt = s_dot
    tau, s_dot = controller.output(t, q, v, *reference(t), s)

(sat: the URDF's effort limits when ``plant_options.torque_limit``; tau_dis: the plant's
disturbance). ``jacobian(t, x)`` is d(dx/dt)/dx, (n, n): Pinocchio's analytic ABA derivatives
(``computeABADerivatives``) composed with the law's :meth:`~prosthand.control.Controller.jacobian`
(central differences by default; the adaptive law's is exact in the estimate). Both take
and return plain arrays, so that::

    from scipy.integrate import solve_ivp
    loop = ClosedLoop(hand, controller, plan)
    sol = solve_ivp(loop.rhs, (plan.t0, plan.tf), loop.x0(), method="Radau", jac=loop.jacobian)

integrates the paper's closed loop (``method = "scipy-radau"`` of :class:`SimulationOptions`
does this with tight tolerances). The Jacobian is dense and mostly zeros (the digits decouple);
for a large loop hand it over as ``jac=lambda t, x: scipy.sparse.csc_matrix(loop.jacobian(t, x))``:
scipy then factorises it with SuperLU instead of a dense LU through OpenBLAS, whose threads made
the paper's 168-state loop 6 to 15 times slower on a loaded 2-core machine.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .._arrays import vector
from .._reading import expect_type
from ..control import Controller
from ..control.base import checked_initial_state
from ..errors import ConfigError, InputError
from ..model import Hand
from .plant import PlantOptions
from .reference import ReferenceTable

__all__ = ["ClosedLoop"]


class ClosedLoop:
    """The right-hand side f(t, x) of the closed loop and its Jacobian, x = [q, v, s] (see the module docstring).

    Args:
        hand: The plant (already perturbed, see :func:`~prosthand.simulation.perturbed_hand`).
        controller: Any :class:`~prosthand.control.Controller` for ``hand.nv`` joints.
        plan: A joint plan (``sample(t)``, ``t0``, ``tf``) or a :class:`ReferenceTable`; a plan is
            tabulated once over [plan.t0, `t_end`] (default plan.tf) at `spacing` s.
        plant_options: Disturbance and torque limits (:class:`PlantOptions`; no measurement noise:
            the right-hand side must be a smooth function of (t, x)).

    Attributes:
        nv, ns: Joints and controller states; ``n = 2 nv + ns`` the state's size.
        reference: The :class:`ReferenceTable` the loop tracks.

    Raises:
        InputError: Arguments of the wrong type, a controller for another number of joints or whose
            initial state does not match its state_names.
        ConfigError: Plant options with measurement noise.
    """

    def __init__(self, hand: Hand, controller: Controller, plan, plant_options: PlantOptions = PlantOptions(), *,
                 t_end: float | None = None, spacing: float = 0.02) -> None:
        expect_type("hand", hand, Hand, "a prosthand.Hand (the plant, e.g. prosthand.load_hand())")
        expect_type("controller", controller, Controller, "a prosthand.control.Controller")
        expect_type("plant_options", plant_options, PlantOptions, "a PlantOptions")
        if controller.nv != hand.nv:
            raise InputError("controller", f"controls {controller.nv} joints, the plant has {hand.nv}")
        if plant_options.noise_q or plant_options.noise_v:
            raise ConfigError("plant.noise_q" if plant_options.noise_q else "plant.noise_v",
                              "ClosedLoop is a smooth right-hand side: measurement noise "
                              f"(noise_q = {plant_options.noise_q:g}, noise_v = {plant_options.noise_v:g}) is "
                              "simulate()'s own (its IMEX integrator draws it on a grid and interpolates it)")
        if isinstance(plan, ReferenceTable):
            self.reference = plan
        elif all(hasattr(plan, name) for name in ("sample", "t0", "tf")):
            self.reference = ReferenceTable(plan, plan.t0, plan.tf if t_end is None else t_end, spacing, nv=hand.nv)
        else:
            raise InputError("plan", "expected a joint plan (sample(t), t0, tf) or a ReferenceTable, got "
                             f"{type(plan).__name__}", plan)
        self.hand, self.controller = hand, controller
        self.nv, self.ns = hand.nv, checked_initial_state(controller).size
        self.n = 2 * self.nv + self.ns
        self._model, self._data = hand.model, hand.model.createData()
        self._limit = hand.effort if plant_options.torque_limit else None
        self._disturbance = plant_options.disturbance.function(hand.nv)

    def x0(self, q0=None, v0=None) -> np.ndarray:
        """The initial state [q0, v0, controller.initial_state()], (n,); q0, v0 (nv,) default zeros."""
        nv = self.nv
        q = np.zeros(nv) if q0 is None else vector("q0", q0, nv)
        v = np.zeros(nv) if v0 is None else vector("v0", v0, nv)
        return np.concatenate([q, v, self.controller.initial_state()])

    def _split(self, x):
        nv = self.nv
        return x[:nv], x[nv:2 * nv], x[2 * nv:]

    def _law(self, t, x):
        """(q, v, s), the reference at t, the law's (tau, s_dot) and the applied torque (saturated, N m)."""
        q, v, s = self._split(np.asarray(x, dtype=float))
        ref = self.reference(t)
        tau, s_dot = self.controller.output(t, q, v, *ref, s)
        applied = tau if self._limit is None else np.clip(tau, -self._limit, self._limit)
        return q, v, s, ref, tau, s_dot, applied

    def _plant_torque(self, t, applied):
        return applied if self._disturbance is None else applied + self._disturbance(np.array([t]))[0]

    def torque(self, t: float, x: np.ndarray) -> np.ndarray:
        """The commanded torque at (t, x), after saturation and before the disturbance, (nv,) N m."""
        return self._law(t, x)[-1]

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """dx/dt = [v, q_ddot, s_dot] at time `t` (s) and state `x` (n,): (n,) rad/s, rad/s^2, state units/s."""
        q, v, _, _, _, s_dot, applied = self._law(t, x)
        a = pin.aba(self._model, self._data, q, v, self._plant_torque(t, applied))
        return np.concatenate([v, a, s_dot])

    def jacobian(self, t: float, x: np.ndarray) -> np.ndarray:
        """d rhs / d x at (t, x), (n, n) (a saturated joint's torque does not depend on the state)."""
        q, v, s, ref, tau, _, applied = self._law(t, x)
        nv, ns = self.nv, self.ns
        ddq_dq, ddq_dv, m_inv = pin.computeABADerivatives(self._model, self._data, q, v,
                                                          self._plant_torque(t, applied))
        lin = self.controller.jacobian(t, q, v, *ref, s)
        tq, tv, ts = lin.Tq, lin.Tv, lin.Ts
        if self._limit is not None:
            free = (np.abs(tau) < self._limit).astype(float)[:, None]
            tq, tv, ts = tq * free, tv * free, ts * free
        jac = np.zeros((self.n, self.n))
        jac[:nv, nv:2 * nv] = np.eye(nv)
        jac[nv:2 * nv, :nv] = ddq_dq + m_inv @ tq
        jac[nv:2 * nv, nv:2 * nv] = ddq_dv + m_inv @ tv
        if ns:
            jac[nv:2 * nv, 2 * nv:] = m_inv @ ts
            jac[2 * nv:, :nv], jac[2 * nv:, nv:2 * nv] = lin.Sq, lin.Sv
            jac[2 * nv:, 2 * nv:] = np.zeros((ns, ns)) if lin.Ss is None else lin.Ss
        return jac
