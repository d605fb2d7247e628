"""The MuJoCo contact plant is the same hand as Pinocchio's: M(q), g(q), free-motion trajectories; its rod
falls as a body in free fall once released; a URDF without pads is refused for a grasp."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import prosthand
from prosthand.contact import GraspConfig
from prosthand.contact.scenario import build_controller
from prosthand.errors import ConfigError, URDFError
from prosthand.planning import paper_plan
from prosthand.plants import FreeMotionPlant, MujocoPlant, Rod, run_sampled
from prosthand.simulation import Perturbation, perturbed_hand

EQUIVALENCE_HORIZON_S = 20.0  # the paper's 20 s (about 15 s of CI for both plants; they agree to 4e-14 deg)


@pytest.mark.parametrize("scaled", [False, True])
def test_mass_matrix_and_gravity_equal_pinocchios(hand, scaled):
    # a perturbed hand (the little finger twice as heavy) shows the inertias come from the Pinocchio model
    true = perturbed_hand(hand, Perturbation(mass_scale={"little": 2.0})) if scaled else hand
    plant = MujocoPlant(true)
    pin.seed(7)
    for _ in range(20):
        q = pin.randomConfiguration(true.model)
        m_ref, g_ref = true.mass_matrix(q), true.gravity(q)
        np.testing.assert_allclose(plant.mass_matrix(q), m_ref, rtol=0, atol=1e-12 * np.abs(m_ref).max())
        np.testing.assert_allclose(plant.gravity(q), g_ref, rtol=0, atol=1e-12 * np.abs(g_ref).max())


@pytest.mark.slow
def test_free_motion_trajectories_agree_with_the_pinocchio_plant(hand):
    config = GraspConfig()
    controller = build_controller(hand, config, {d: np.array([1.0, 0.0, 0.0]) for d in hand.digits})
    plan = paper_plan(hand)
    runs = [run_sampled(plant, controller, plan, duration=EQUIVALENCE_HORIZON_S, rate=config.rate)
            for plant in (FreeMotionPlant(hand, timestep=config.timestep), MujocoPlant(hand, timestep=config.timestep))]
    assert runs[0].t.size == runs[1].t.size > 100
    assert np.degrees(np.abs(runs[0].q - runs[1].q)).max() < 0.01
    assert np.degrees(np.abs(runs[0].q - runs[0].q_desired)).max() > 0.01  # the motion is not trivial


def test_released_rod_falls_freely(hand):
    rod = Rod(mass=0.1, friction=0.5)
    plant = MujocoPlant(hand, rod, timestep=5e-4)
    open_hand = np.zeros(hand.nv)  # straight digits: far from the rod
    plant.reset(open_hand, np.zeros(hand.nv))
    plant.step(np.zeros(hand.nv), 0.1)
    held = plant.object_pose()
    assert abs(held[2] - rod.centre[2]) < 1e-4  # the support holds it (a stiff weld sags 0.03 mm)
    plant.release_support()
    plant.step(np.zeros(hand.nv), 0.1)
    fallen = plant.object_pose()
    np.testing.assert_allclose(fallen[2] - held[2], -0.5 * 9.81 * 0.1**2, rtol=0.02)
    np.testing.assert_allclose(fallen[:2], held[:2], atol=1e-9)
    assert not plant.touching().any()


def test_urdf_without_pads_is_refused_for_a_grasp(hand, tmp_path):
    text = Path(hand.urdf_path).read_text(encoding="utf-8")
    stripped = re.sub(r'\s*<collision name="thumb_pad">.*?</collision>', "", text, flags=re.S)
    assert stripped != text
    path = tmp_path / "no_pads.urdf"
    path.write_text(stripped, encoding="utf-8")
    with pytest.raises(URDFError, match="thumb.*pad"):
        MujocoPlant(prosthand.load_hand(path), Rod())
    MujocoPlant(prosthand.load_hand(path))  # the hand alone needs no pads


@pytest.mark.parametrize("key, kwargs", [("object.mass", {"mass": -1.0}), ("object.mass", {"mass": float("nan")}),
                                         ("object.friction", {"friction": 0.0}),
                                         ("object.size", {"size": (0.01, 0.0, 0.01)})])
def test_rod_checks_its_values(key, kwargs):
    with pytest.raises(ConfigError, match=re.escape(key)):
        Rod(**kwargs)


def test_simulate_runs_a_plant_object_as_the_sampled_path_does(hand):
    """``simulate(plant_object, ...)`` (sampled control) is the Plant loop; on the free-motion plant with RK4 at
    the control period it follows the sampled path of ``simulate(hand, ...)`` (RK4 substeps of ``dt``)."""
    from prosthand.simulation import SimulationOptions, simulate

    config = GraspConfig()
    controller = build_controller(hand, config, {d: np.array([1.0, 0.0, 0.0]) for d in hand.digits})
    plan = paper_plan(hand)
    start = tuple(plan.sample(0.0)[0][0])
    options = SimulationOptions(duration=0.5, control="sampled", rate=2000.0, dt=5e-4, q0=start)
    by_hand = simulate(hand, controller, plan, options)
    by_plant = simulate(MujocoPlant(hand, timestep=5e-4), controller, plan, options)
    assert by_plant.metadata["plant"] == "mujoco"
    common = np.intersect1d(np.round(by_hand.t, 9), np.round(by_plant.t, 9))
    assert common.size > 20
    pick = lambda r: r.q[np.isin(np.round(r.t, 9), common)]  # noqa: E731
    assert np.degrees(np.abs(pick(by_hand) - pick(by_plant))).max() < 1e-6
    with pytest.raises(ConfigError, match="sampled"):
        simulate(MujocoPlant(hand), controller, plan, SimulationOptions(duration=0.1))


def test_mujoco_is_imported_only_for_its_plant():
    import subprocess
    import sys

    code = ("import sys, prosthand.plants as p, prosthand.simulation, prosthand.outputs; "
            "assert 'mujoco' not in sys.modules; p.MujocoPlant; assert 'mujoco' in sys.modules; "
            "from prosthand.plants import Rod, ContactSample")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
