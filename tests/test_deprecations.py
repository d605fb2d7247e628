"""Renamed names kept for one release: each old name warns (DeprecationWarning) and gives the new one's values;
the package itself uses none of them (a short run, its metrics, files and plots with the warning an error)."""

from __future__ import annotations

import io
import json
import warnings
import zipfile

import numpy as np
import pytest

from prosthand.control import AdaptiveController, Controller, Gains, PDController, tracking_errors
from prosthand.errors import InputError
from prosthand.outputs import summary
from prosthand.planning import paper_plan
from prosthand.simulation import PlantOptions, SimulationOptions, SimulationResult, check_simulation, simulate


@pytest.fixture(scope="module")
def plan(hand):
    return paper_plan(hand)


@pytest.fixture(scope="module")
def short(hand, plan):
    return simulate(hand, PDController(hand.nv), plan, SimulationOptions(duration=1.2, output_rate=100.0))


def _state(nv, rng):
    return tuple(rng.normal(size=nv) for _ in range(5))


def test_the_package_emits_no_deprecation_warning_of_its_own(hand, plan, tmp_path):
    """A short adaptive run, its metrics, summary, files (npz round trip, CSV) and every plot kind, with
    DeprecationWarning an error."""
    import matplotlib

    matplotlib.use("Agg")
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        law = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters))
        result = simulate(hand, law, plan, SimulationOptions(duration=1.1, output_rate=100.0), PlantOptions())
        metrics = result.metrics(after=0.5)
        info = summary(result, "paper", "adaptive", "standard")
        back = SimulationResult.load(result.save(tmp_path / "r.npz"))
        result.to_csv(tmp_path / "r.csv")
        for kind, extra in (("errors", {}), ("angles", {"hand": hand}), ("torques", {"hand": hand}),
                            ("estimates", {})):
            result.plot(kind, digit="index", **extra)
    assert all(m.after_s == 0.5 for m in metrics)
    np.testing.assert_array_equal(back.q_desired, result.q_desired)
    assert info["joints"][0]["max_abs_err_after_1s_deg"] == result.metrics(after=1.0)[0].max_abs_err_after_deg


def test_result_qd_and_qd_dot_warn_and_are_the_reference(short):
    with pytest.warns(DeprecationWarning, match="'qd' is deprecated, use 'q_desired'"):
        np.testing.assert_array_equal(short.qd, short.q_desired)
    with pytest.warns(DeprecationWarning, match="'qd_dot' is deprecated, use 'q_dot_desired'"):
        np.testing.assert_array_equal(short.qd_dot, short.q_dot_desired)
    fields = {k: getattr(short, k) for k in ("t", "q", "v", "tau", "state", "joint_names", "digits", "state_names")}
    with pytest.warns(DeprecationWarning) as caught:
        built = SimulationResult(qd=short.q_desired, qd_dot=short.q_dot_desired, **fields)
    assert len(caught) == 2 and all("SimulationResult.__init__()" in str(w.message) for w in caught)
    np.testing.assert_array_equal(built.q_desired, short.q_desired)
    np.testing.assert_array_equal(built.q_dot_desired, short.q_dot_desired)


def test_metrics_field_says_what_it_is_and_the_old_name_warns(short):
    """metrics(after=a): max_abs_err_after_deg over t >= t0 + a (checked against the errors themselves), after_s = a;
    the old max_abs_err_after_1s_deg warns and gives the same number."""
    err = np.degrees(np.abs(short.q_desired - short.q))
    for after in (1.0, 0.3):
        metrics = short.metrics(after=after)
        late = short.t - short.t[0] >= after - 1e-12
        for m in metrics:
            k = short.joint_names.index(m.name)
            assert m.after_s == after and m.max_abs_err_after_deg == pytest.approx(err[late, k].max(), rel=1e-12)
            with pytest.warns(DeprecationWarning, match="max_abs_err_after_1s_deg"):
                assert m.max_abs_err_after_1s_deg == m.max_abs_err_after_deg


def test_a_results_file_with_the_old_qd_keys_still_loads(short, tmp_path):
    """A file as earlier releases wrote it (the reference under qd, qd_dot): load gives it as q_desired."""
    path = short.save(tmp_path / "new.npz")
    with zipfile.ZipFile(path) as archive:
        members = {name[:-4]: np.load(io.BytesIO(archive.read(name))) for name in archive.namelist()}
    assert "q_desired" in members and "qd" not in members  # new files have the new keys
    members["qd"], members["qd_dot"] = members.pop("q_desired"), members.pop("q_dot_desired")
    old = tmp_path / "old.npz"
    np.savez_compressed(old, **members)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        back = SimulationResult.load(old)
    np.testing.assert_array_equal(back.q_desired, short.q_desired)
    np.testing.assert_array_equal(back.q_dot_desired, short.q_dot_desired)
    assert json.dumps(back.metadata, default=str) == json.dumps(short.metadata, default=str)


def test_simulate_plant_keyword_warns_and_is_plant_options(hand, plan):
    options, plant = SimulationOptions(duration=0.2), PlantOptions(torque_limit=True)
    law = PDController(hand.nv, Kp=2.0)
    want = simulate(hand, law, plan, options, plant_options=plant)
    with pytest.warns(DeprecationWarning, match="simulate\\(\\): 'plant' is deprecated, use 'plant_options'"):
        got = simulate(hand, law, plan, options, plant=plant)
    np.testing.assert_array_equal(got.q, want.q)
    with pytest.warns(DeprecationWarning, match="'plant' is deprecated"):
        check_simulation(hand, law, plan, options, plant=plant)
    with pytest.raises(InputError, match="both plant_options and the deprecated plant"):
        simulate(hand, law, plan, options, plant_options=plant, plant=plant)


def test_tracking_errors_and_call_accept_the_old_keywords_with_a_warning(hand, rng):
    q, v, q_desired, q_dot_desired, q_ddot_desired = _state(hand.nv, rng)
    want = tracking_errors(q, v, q_desired, q_dot_desired, q_ddot_desired, 10.0)
    with pytest.warns(DeprecationWarning) as caught:
        got = tracking_errors(q, v, qd=q_desired, qd_dot=q_dot_desired, qd_ddot=q_ddot_desired, Lambda=10.0)
    assert sorted(str(w.message).split(":")[1] for w in caught) == [
        " 'qd' is deprecated, use 'q_desired' (the old name goes in the next release)",
        " 'qd_ddot' is deprecated, use 'q_ddot_desired' (the old name goes in the next release)",
        " 'qd_dot' is deprecated, use 'q_dot_desired' (the old name goes in the next release)"]
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)
    law = PDController(hand.nv)
    with pytest.warns(DeprecationWarning) as caught:
        tau = law(q, v, qd=q_desired, qd_dot=q_dot_desired, qd_ddot=q_ddot_desired)
    assert len(caught) == 3 and all("Controller.__call__()" in str(w.message) for w in caught)
    np.testing.assert_array_equal(tau, law(q, v, q_desired, q_dot_desired, q_ddot_desired))
    with pytest.raises(TypeError, match="q_desired"), pytest.warns(DeprecationWarning):
        law(q, v, q_desired, q_dot_desired, q_ddot_desired, qd=q_desired)


def test_a_law_with_the_old_output_signature_warns_once_and_runs_the_same(hand, plan):
    """output(q, v, qd, qd_dot, qd_ddot, state) without t: a DeprecationWarning when the class is defined
    (its signature is read once, not per call), then the same run as the law written with t."""
    class New(Controller):
        name = "new"

        def __init__(self, nv):
            self.nv, self.state_names = nv, []

        def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
            return 0.1 * (q_desired - q) + 0.01 * (q_dot_desired - v), state

    with pytest.warns(DeprecationWarning) as caught:
        class Old(New):
            def output(self, q, v, qd, qd_dot, qd_ddot, state):
                return 0.1 * (qd - q) + 0.01 * (qd_dot - v), state

            def linearize(self, q, v, qd, qd_dot, qd_ddot, state, *, torque_jacobian=True):
                return Controller.linearize(self, 0.0, q, v, qd, qd_dot, qd_ddot, state,
                                            torque_jacobian=torque_jacobian)
    assert len(caught) == 2 and all(w.filename == __file__ for w in caught)  # output and linearize, pointing here
    assert "Old.output(q, v, qd, qd_dot, qd_ddot, state) has the old signature without the time" in str(caught[0].message)
    assert "Old.linearize(" in str(caught[1].message)
    options = SimulationOptions(duration=0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # nothing more per call
        old = simulate(hand, Old(hand.nv), plan, options)
    new = simulate(hand, New(hand.nv), plan, options)
    np.testing.assert_array_equal(old.q, new.q)


def _defined(body):
    """Run `body` (a class definition) recording every warning: (the warnings, what body returned)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        made = body()
    return caught, made


def test_old_signature_detection_reads_what_the_class_wrote(hand, rng):
    """Old (no t) only where the parameters say so: a staticmethod written with t, *args, a first parameter
    named t with a default state are new (no warning, t arrives); linearize(..., state, torque_jacobian=True)
    with a positional default is old. Each old method warns once, at its class statement (this file), and
    never again per call."""
    nv = hand.nv
    args = tuple(rng.normal(size=nv) for _ in range(5))

    def new_styles():
        class Static(Controller):
            nv = hand.nv

            @staticmethod
            def output(t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
                return q_desired - q + t, state

        class Star(Static):
            def output(self, *args):
                return args[3] - args[1] + args[0], args[-1]

        class Default(Static):
            def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state=None):
                return q_desired - q + t, np.zeros(0)

        return Static, Star, Default

    caught, laws = _defined(new_styles)
    assert not caught
    for law in laws:
        np.testing.assert_allclose(law().output(2.5, *args, np.zeros(0))[0], args[2] - args[0] + 2.5)

    def old_linearize():
        class OldLinearize(PDController):
            def linearize(self, q, v, qd, qd_dot, qd_ddot, state, torque_jacobian=True):
                return Controller.linearize(self, 0.0, q, v, qd, qd_dot, qd_ddot, state, torque_jacobian=torque_jacobian)

        return OldLinearize

    caught, law_class = _defined(old_linearize)
    assert len(caught) == 1 and caught[0].filename == __file__ and "OldLinearize.linearize(" in str(caught[0].message)
    law = law_class(nv)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, _, lin = law.linearize(1.0, *args, np.zeros(0), torque_jacobian="velocity")
        law.linearize(1.0, *args, np.zeros(0))
    assert lin.Tq is None
    np.testing.assert_allclose(lin.Tv, -np.diag(law.Kd))


def test_old_laws_calling_super_and_mixins_still_run(hand, rng):
    """An old subclass of an old law calling super().output(q, v, ...) gets what it wrote; an old output from a
    mixin (no Controller) is adapted for the class that uses it, named with both; an old subclass of a
    prosthand law is told that its super() calls need t."""
    nv = hand.nv
    args = tuple(rng.normal(size=nv) for _ in range(5))

    def classes():
        class Parent(Controller):
            nv = hand.nv

            def output(self, q, v, qd, qd_dot, qd_ddot, state):
                return qd - q, state

        class Child(Parent):
            def output(self, q, v, qd, qd_dot, qd_ddot, state):
                tau, s_dot = super().output(q, v, qd, qd_dot, qd_ddot, state)
                return 2.0 * tau, s_dot

        class Mixin:
            def output(self, q, v, qd, qd_dot, qd_ddot, state):
                return qd_dot - v, state

        class Mixed(Mixin, Controller):
            nv = hand.nv

        class OnPD(PDController):
            def output(self, q, v, qd, qd_dot, qd_ddot, state):
                return super().output(0.0, q, v, qd, qd_dot, qd_ddot, state)

        return Parent, Child, Mixed, OnPD

    caught, (parent, child, mixed, on_pd) = _defined(classes)
    messages = [str(w.message) for w in caught]
    assert len(caught) == 4 and all(w.filename == __file__ and w.category is DeprecationWarning for w in caught)
    assert "Mixed.output(q, v, qd, qd_dot, qd_ddot, state), inherited from" in messages[2]
    assert "Mixin," in messages[2]
    assert "super().output(...)) must then pass t first too" in messages[3]
    assert "super()" not in messages[1]  # Child's parent is old itself: its old call is passed on
    state = np.zeros(0)
    np.testing.assert_allclose(child().output(0.3, *args, state)[0], 2.0 * (args[2] - args[0]))
    np.testing.assert_allclose(mixed().output(0.3, *args, state)[0], args[3] - args[1])
    law = on_pd(nv)
    np.testing.assert_allclose(law.output(0.3, *args, state)[0], PDController(nv).output(0.3, *args, state)[0])


def test_every_renamed_name_warns_at_the_callers_line(hand, plan, short, rng):
    """The warning's file is the user's (stacklevel right), for every old name: simulate/check_simulation(plant=),
    SimulationResult.qd/.qd_dot and its constructor keywords, JointMetrics.max_abs_err_after_1s_deg,
    tracking_errors' and Controller.__call__'s qd keywords."""
    q, v, q_desired, q_dot_desired, q_ddot_desired = _state(hand.nv, rng)
    law, options = PDController(hand.nv), SimulationOptions(duration=0.02)
    fields = {k: getattr(short, k) for k in ("t", "q", "v", "tau", "state", "joint_names", "digits", "state_names")}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simulate(hand, law, plan, options, plant=PlantOptions())
        check_simulation(hand, law, plan, options, plant=PlantOptions())
        short.qd, short.qd_dot, short.metrics()[0].max_abs_err_after_1s_deg
        SimulationResult(qd=short.q_desired, qd_dot=short.q_dot_desired, **fields)
        tracking_errors(q, v, qd=q_desired, qd_dot=q_dot_desired, qd_ddot=q_ddot_desired, Lambda=10.0)
        law(q, v, qd=q_desired, qd_dot=q_dot_desired, qd_ddot=q_ddot_desired)
    assert len(caught) == 13
    assert all(w.category is DeprecationWarning and w.filename == __file__ for w in caught), \
        [(w.filename, str(w.message)) for w in caught if w.filename != __file__]
