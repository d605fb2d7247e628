"""A grasp run's result: the hand's histories, the rod's pose and the per-digit contact forces over time.

:class:`GraspResult` holds the joint histories as a :class:`~prosthand.simulation.SimulationResult`
(``simulation``) and, on the same time grid, the rod's pose and each digit's pad-rod contact
force; ``summary()`` is the ``prosthand grasp --json`` document; ``save`` writes ``.npz`` and
``to_csv`` the rod's pose and the contact forces as CSV (both atomically).
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._arrays import jsonable
from .._files import write_atomic
from ..simulation import SimulationResult

__all__ = ["GraspResult"]


@dataclass(frozen=True)
class GraspResult:
    """One grasp run.

    Attributes:
        simulation: The joint histories (t, q, v, tau, the controller's state), SI.
        t: (N,) time of the object and contact histories, s (the simulation's output grid).
        object_pose: (N, 7) the rod's centre (m) and quaternion (w, x, y, z), hand frame.
        contact_force: (N, n_digits, 3) force each pad exerts on the rod, hand frame, N.
        normal_force, tangential_force: (N, n_digits) its normal part and |tangential part|, N.
        in_contact: (N, n_digits) bool. contact_point: (N, n_digits, 3) where (NaN without contact), m.
        digits: the digit names.
        config: The :class:`~prosthand.contact.GraspConfig` as a dict. wall_time_s: s.
    """

    simulation: SimulationResult
    t: np.ndarray
    object_pose: np.ndarray
    contact_force: np.ndarray
    normal_force: np.ndarray
    tangential_force: np.ndarray
    in_contact: np.ndarray
    contact_point: np.ndarray
    digits: list[str]
    config: dict[str, Any]
    wall_time_s: float

    @classmethod
    def from_log(cls, simulation: SimulationResult, log: list[tuple], config, digits: list[str],
                 wall: float) -> "GraspResult":
        """From the observer's rows (t, pose, force, normal, tangential, in_contact, point)."""
        cols = list(zip(*log))
        return cls(simulation=simulation, t=np.array(cols[0]), object_pose=np.array(cols[1]),
                   contact_force=np.array(cols[2]), normal_force=np.array(cols[3]),
                   tangential_force=np.array(cols[4]), in_contact=np.array(cols[5], dtype=bool),
                   contact_point=np.array(cols[6]), digits=digits,
                   config=config.to_dict(), wall_time_s=float(wall))

    # the verdict ------------------------------------------------------------------------------
    @property
    def release_time(self) -> float:
        return float(self.config["release_time"])

    def displacement(self) -> np.ndarray:
        """(N,) distance of the rod's centre from its pose at the release, m (0 before the release)."""
        i0 = min(int(np.searchsorted(self.t, self.release_time - 1e-12)), len(self.t) - 1)
        d = np.linalg.norm(self.object_pose[:, :3] - self.object_pose[i0, :3], axis=1)
        d[: i0 + 1] = 0.0
        return d

    @property
    def drop_time(self) -> float | None:
        """The first time the rod is ``drop_distance`` from its release pose, s, or ``None`` (held)."""
        beyond = np.flatnonzero(self.displacement() > self.config["drop_distance"])
        return float(self.t[beyond[0]]) if beyond.size else None

    @property
    def held(self) -> bool:
        """The rod did not drop (see :attr:`drop_time`) over a run that reached its end."""
        return bool(self.drop_time is None and self.t.size > 0 and self.t[-1] >= self.config["duration"] - 1e-9)

    @property
    def slip_mm(self) -> float:
        """The largest displacement of the rod's centre from its pose at the release, over the hold, mm."""
        return float(1e3 * self.displacement().max()) if self.t.size else 0.0

    def friction_ratio(self) -> np.ndarray:
        """(N, n_digits) |f_t| / (mu f_n) where the pad touches (0 elsewhere): 1 is sliding."""
        mu = self.config["friction"]
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = self.tangential_force / (mu * self.normal_force)
        return np.where(self.in_contact & (self.normal_force > 1e-9), ratio, 0.0)

    def summary(self) -> dict[str, Any]:
        """The ``prosthand grasp --json`` document (see the README)."""
        sim, cfg = self.simulation, self.config
        ratio = self.friction_ratio()
        hold = self.t >= self.release_time
        contacts = []
        for k, digit in enumerate(self.digits):
            fn = self.normal_force[:, k]
            contacts.append({"digit": digit, "mean_normal_force_N": float(fn[hold].mean()) if hold.any() else 0.0,
                             "max_normal_force_N": float(fn.max()) if fn.size else 0.0,
                             "max_friction_ratio": float(ratio[hold, k].max()) if hold.any() else 0.0})
        approach = sim.t > cfg["approach_time"]
        joints = []
        effort = sim.metadata.get("effort")
        for k in (i for idx in sim.digits.values() for i in idx):  # digit by digit, thumb first
            joints.append({"name": sim.joint_names[k], "digit": sim.digit_of(k),
                           "peak_torque_Nm": float(np.abs(sim.tau[:, k]).max()) if sim.t.size else 0.0,
                           "peak_torque_after_approach_Nm": float(np.abs(sim.tau[approach, k]).max())
                           if approach.any() else 0.0,
                           "effort_limit_Nm": None if effort is None else float(effort[k])})
        estimate = float(sim.state[-1, -2]) if cfg["gamma_mass"] > 0 and sim.t.size else None
        return {"scenario": "grasp", "plant": sim.metadata.get("plant", "mujoco"), "controller": "grasp",
                "object_mass_kg": cfg["object_mass"], "friction": cfg["friction"],
                "duration_s": float(sim.t[-1] - sim.t[0]) if sim.t.size else 0.0,
                "release_time_s": self.release_time, "wall_time_s": self.wall_time_s,
                "steps": sim.metadata.get("steps"), "held": self.held, "drop_time_s": self.drop_time,
                "slip_mm": self.slip_mm, "contacts": contacts, "joints": joints,
                "object_mass_estimate_kg": estimate, "rate_Hz": cfg["rate"], "timestep_s": cfg["timestep"],
                "config": cfg}

    # files ------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write ``.npz`` (atomically): the simulation's keys (see ``SimulationResult.save``) plus
        object_t, object_pose, contact_force, normal_force, tangential_force, in_contact, contact_point, contact_digits
        and grasp_config (JSON)."""
        buf = io.BytesIO()
        sim = self.simulation
        np.savez_compressed(
            buf, t=sim.t, q=sim.q, v=sim.v, q_desired=sim.q_desired, q_dot_desired=sim.q_dot_desired, tau=sim.tau,
            state=sim.state, joint_names=np.array(sim.joint_names), state_names=np.array(sim.state_names, dtype=str),
            digits=np.array(json.dumps({d: list(i) for d, i in sim.digits.items()})),
            metadata=np.array(json.dumps(sim.metadata, default=jsonable)), object_t=self.t,
            object_pose=self.object_pose, contact_force=self.contact_force, normal_force=self.normal_force,
            tangential_force=self.tangential_force, in_contact=self.in_contact, contact_point=self.contact_point,
            contact_digits=np.array(self.digits), grasp_config=np.array(json.dumps(self.config)))
        return write_atomic(path, buf.getvalue())

    def to_csv(self, path: str | Path) -> Path:
        """Write the rod's pose and the contact forces over time as CSV (atomically): a ``# `` comment line,
        then columns t_s, rod_x_m, rod_y_m, rod_z_m, rod_qw, rod_qx, rod_qy, rod_qz and per digit
        <digit>_fx_N, _fy_N, _fz_N, _normal_N, _tangential_N, _contact (0/1)."""
        out = io.StringIO()
        out.write(f"# prosthand grasp: the rod's pose and the pad-rod contact forces (hand frame, SI); "
                  f"config {json.dumps(self.config)}\n")
        writer = csv.writer(out, lineterminator="\n")
        head = ["t_s", "rod_x_m", "rod_y_m", "rod_z_m", "rod_qw", "rod_qx", "rod_qy", "rod_qz"]
        for d in self.digits:
            head += [f"{d}_fx_N", f"{d}_fy_N", f"{d}_fz_N", f"{d}_normal_N", f"{d}_tangential_N", f"{d}_contact"]
        writer.writerow(head)
        n = self.t.size
        table = np.column_stack([self.t, self.object_pose] + [
            np.column_stack([self.contact_force[:, k], self.normal_force[:, k], self.tangential_force[:, k],
                             self.in_contact[:, k].astype(float)]) for k in range(len(self.digits))]) \
            if n else np.zeros((0, len(head)))
        for row in table:
            out.write(",".join(f"{x:.10g}" for x in row) + "\n")
        return write_atomic(path, out.getvalue().encode("utf-8"))
