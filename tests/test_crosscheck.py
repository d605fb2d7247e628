"""``run_crosscheck`` and ``prosthand crosscheck``: results, errata, JSON shape and exit codes."""

from __future__ import annotations

import json

import pytest

from prosthand import cli
from prosthand.crosscheck import TOLERANCE, run_crosscheck
from prosthand.dynamics import closed_form

from conftest import ALLEGRO, DOUBLE_PENDULUM

CHECK_KEYS = {"digit", "quantity", "max_abs_err", "max_rel_err", "passed"}
ERRATUM_KEYS = {"id", "equation", "term", "printed", "correct", "max_abs_torque_err_Nm", "confirmed"}


@pytest.fixture(scope="module")
def report(hand):
    return run_crosscheck(hand, samples=1000)


def test_the_hand_passes(report, hand):
    assert report.passed and report.samples == 1000
    assert all(c.max_rel_err <= TOLERANCE for c in report.checks)
    per_digit = {c.quantity for c in report.checks if c.digit == "index"}
    for quantity in ("M", "C (Christoffel)", "c = C v", "G", "Y pi_b", "K pi = pi_b", "FK position (hand)",
                     "FK(IK) elbow up", "FK(IK) elbow down", "IK(FK) both branches", "plan qd' = J^-1 xd'",
                     "plan qd''", "App. A fixed G"):
        assert quantity in per_digit
    assert {c.digit for c in report.checks} == set(hand.digits) | {"hand"}


def test_errata_are_confirmed_with_their_torque_errors(report):
    errata = {e.id: e for e in report.errata}
    assert set(errata) == {"D1", "D2", "D3", "D4", "K1"}
    for key in ("D1", "D2", "D3", "D4"):
        e = errata[key]
        assert e.confirmed and e.unit == "N m"
        assert e.max_abs_torque_err_Nm == e.max_abs_err > 1e-6  # N m; round-off is near 1e-18 N m here
        assert e.corrected_max_abs_err < 1e-15
    assert errata["D3"].digits == ("thumb",) and errata["D1"].digits == ("index", "middle", "ring", "little")
    assert "coincide on this hand's numbers" in errata["D1"].term  # m1 = m2 on the paper's hand
    assert errata["K1"].confirmed and errata["K1"].max_abs_torque_err_Nm is None and errata["K1"].unit == "m"
    assert errata["K1"].max_abs_err > 1e-3  # millimetres off at the fingertip


def test_json_has_the_issue_shape(report):
    data = json.loads(report.to_json())
    assert set(data) == {"samples", "checks", "errata"} and data["samples"] == 1000
    assert all(set(c) == CHECK_KEYS for c in data["checks"])
    assert all(set(e) == ERRATUM_KEYS for e in data["errata"])
    assert len(data["checks"]) == len(report.checks)


def test_the_double_pendulum_passes(pendulum):
    result = run_crosscheck(pendulum, samples=300)
    assert result.passed
    assert [e.id for e in result.errata] == ["D2", "D3"]  # the thumb's structure only
    assert all(e.confirmed for e in result.errata)


def test_cli_exit_codes(capsys, monkeypatch):
    assert cli.main(["crosscheck", "--samples", "20", "--json", "--seed", "3"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["samples"] == 20 and all(c["passed"] for c in data["checks"])
    assert cli.main(["crosscheck", "--urdf", str(DOUBLE_PENDULUM), "--samples", "20"]) == 0
    out = capsys.readouterr().out
    assert "passed: all" in out and "D3" in out and "joint" in out
    assert cli.main(["crosscheck", "--urdf", str(ALLEGRO), "--lenient-inertia", "--samples", "5"]) == 2
    err = capsys.readouterr().err
    assert "digit 'joint_0.0'" in err and "joint 'joint_1.0'" in err
    with pytest.raises(SystemExit):
        cli.main(["crosscheck", "--samples", "0"])


def test_cli_fails_when_the_closed_form_is_wrong(capsys, monkeypatch):
    """A gravity term off by one part in a million fails the G and regressor-free checks: exit 1."""
    true_gravity = closed_form.gravity
    monkeypatch.setattr(closed_form, "gravity", lambda chain, q, base=None: true_gravity(chain, q, base) * (1 + 1e-6))
    assert cli.main(["crosscheck", "--samples", "20", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    failed = {(c["digit"], c["quantity"]) for c in data["checks"] if not c["passed"]}
    assert failed == {(digit, "G") for digit in ("thumb", "index", "middle", "ring", "little")}


def test_a_one_joint_chain(tmp_path):
    """The double pendulum with its second joint fixed: Pinocchio's one-column Jacobians, no IK, no plan."""
    from prosthand import load_hand

    text = DOUBLE_PENDULUM.read_text().replace('name="joint2"\n    type="revolute"', 'name="joint2"\n    type="fixed"')
    assert text.count('type="fixed"') == 2
    (tmp_path / "one.urdf").write_text(text)
    result = run_crosscheck(load_hand(tmp_path / "one.urdf"), samples=50)
    assert result.passed and result.errata == ()
    assert {c.quantity for c in result.checks} >= {"M", "G", "J", "J dot", "K pi = pi_b"}
