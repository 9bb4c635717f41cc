"""Roll coupling: the continuation against PITCON's published limit points and the exactness of a fold."""

import json
from pathlib import Path

import numpy as np
import pytest

from inversion_gym.aircraft import load_condition
from inversion_gym.analysis import (
    JUMP_AILERON,
    JUMP_ELEVATOR,
    PITCON_ELEVATORS,
    PseudoSteady,
    aileron_ramp,
    continue_branch,
    law_roll,
    pitcon_model,
    roll_coupling,
    trim,
)
from inversion_gym.dynamics import B, state_derivative

from . import cli

ROOT = Path(__file__).resolve().parents[1]

#: PITCON's documented aileron limit points (Rheinboldt & Burkardt, ACM TOMS 596), in order along the
#: branch that leaves the trim with the aileron decreasing.
PITCON_LIMIT_POINTS = {-0.008: [-0.204973, 0.006200, -0.377660], 0.0: [-0.186908, 0.510158]}


@pytest.fixture(scope="module")
def branches():
    return roll_coupling()


def _independent_xdot(system, w):
    """Eq. (1)'s first five rows straight from ``dynamics`` (not through ``PseudoSteady``)."""
    x = np.array([*w[:5], system.phi, system.theta])
    u = np.array([w[5], system.rudder, system.elevator])
    return state_derivative(x, u, system.params)[:5]


def _forward_jacobian(system, w, h=1e-7):
    """dF/dz by one-sided differences of ``dynamics`` (another step, another formula)."""
    f0 = _independent_xdot(system, w)
    cols = []
    for i in range(5):
        wi = np.array(w, dtype=float)
        wi[i] += h
        cols.append((_independent_xdot(system, wi) - f0) / h)
    return np.column_stack(cols)


def _unstable(system, w):
    return int(np.sum(np.linalg.eigvals(_forward_jacobian(system, w)).real > 0))


def test_trim_matches_the_parameter_files_check_value():
    # aircraft_parameters.json: with g/V = 0, alpha0 = 0, de = -0.05, da = dr = 0 the steady state is
    # (p, q, r, dalpha, beta) = (0.0010600, 0.051206, 0.0000580, 0.059606, 0.0000265).
    w = trim(PseudoSteady(pitcon_model(), -0.05))
    np.testing.assert_allclose(w[:5], [0.0010600, 0.051206, 0.0000580, 0.059606, 0.0000265], atol=6e-7)


def test_jacobian_against_the_input_matrix_and_forward_differences():
    system = PseudoSteady(load_condition("I"), 0.03, rudder=0.01, phi=0.4, theta=0.2)
    w = np.array([1.5, -0.2, 0.3, 0.05, -0.04, -0.3])
    J = system.jacobian(w)
    x = np.array([*w[:5], system.phi, system.theta])
    np.testing.assert_allclose(J[:, 5], B(x, system.params)[:5, 0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(J[:, :5], _forward_jacobian(system, w), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("elevator", sorted(PITCON_LIMIT_POINTS))
def test_pitcons_limit_points_are_found(branches, elevator):
    decreasing = branches[elevator][0]
    found = [lp.aileron for lp in decreasing.limit_points]
    assert len(found) == len(PITCON_LIMIT_POINTS[elevator])
    np.testing.assert_allclose(found, PITCON_LIMIT_POINTS[elevator], atol=1e-4)


def test_every_limit_point_is_a_fold(branches):
    count = 0
    for elevator, pieces in branches.items():
        system = PseudoSteady(pitcon_model(), elevator)
        for branch in pieces:
            turns = np.flatnonzero(np.diff(np.sign(np.diff(branch.aileron))) != 0) + 1
            assert len(turns) == len(branch.limit_points)
            for lp, k in zip(branch.limit_points, turns, strict=True):
                w = np.array([*lp.state, lp.aileron])
                assert np.max(np.abs(_independent_xdot(system, w))) <= 1e-10
                sv = np.linalg.svd(_forward_jacobian(system, w), compute_uv=False)
                assert sv[-1] <= 1e-6 * sv[0], (elevator, lp.aileron, sv)
                # the aileron is extreme there: the branch's neighbouring points lie on one side of it
                assert (branch.aileron[k - 1] - lp.aileron) * (branch.aileron[k + 1] - lp.aileron) > 0
                before, after = _unstable(system, branch.w[k - 1]), _unstable(system, branch.w[k + 1])
                assert abs(before - after) == 1, (elevator, lp.aileron, before, after)
                count += 1
    assert count == 16


def test_limit_points_are_located_to_1e_8(branches):
    """Against another formulation and solver: the fold system F = 0, dF/dz v = 0, |v|^2 = 1 (Moore &
    Spence) in (z, da, v), solved by scipy's MINPACK hybrid method from a start 1e-3 off."""
    from scipy.optimize import root

    for elevator in (-0.008, 0.0):
        system = PseudoSteady(pitcon_model(), elevator)
        for lp in branches[elevator][0].limit_points:
            w = np.array([*lp.state, lp.aileron])
            v0 = np.linalg.svd(_forward_jacobian(system, w))[2][-1]

            def fold(y, system=system):
                w, v = y[:6], y[6:]
                h = 1e-4  # F is quadratic: the central difference along v is exact
                jv = (
                    _independent_xdot(system, w + h * np.append(v, 0))
                    - _independent_xdot(system, w - h * np.append(v, 0))
                ) / (2 * h)
                return np.concatenate([_independent_xdot(system, w), jv, [v @ v - 1.0]])

            sol = root(fold, np.concatenate([w + 1e-3, v0]), method="hybr", options={"xtol": 1e-14})
            assert np.max(np.abs(fold(sol.x))) < 1e-10  # (MINPACK may flag slow progress at this accuracy)
            assert abs(sol.x[5] - lp.aileron) <= 1e-8, (elevator, sol.x[5], lp.aileron)


def test_branches_are_followed_both_ways_to_the_aileron_bound(branches):
    assert sorted(branches) == sorted(PITCON_ELEVATORS)
    for pieces in branches.values():
        assert len(pieces) == 2
        for branch in pieces:
            assert abs(branch.aileron[0]) == 0.0
            assert np.all(np.abs(branch.aileron[:-1]) <= 1.0) and abs(branch.aileron[-1]) > 1.0
            system = PseudoSteady(pitcon_model(), branch.elevator)
            worst = max(np.max(np.abs(_independent_xdot(system, w))) for w in branch.w)
            assert worst <= 1e-9
        # opposite directions from the trim
        assert np.sign(pieces[0].aileron[1]) == -1 and np.sign(pieces[1].aileron[1]) == 1


def test_continue_branch_rejects_a_bad_direction():
    system = PseudoSteady(pitcon_model(), 0.0)
    with pytest.raises(ValueError, match="direction"):
        continue_branch(system, trim(system), direction=0)


def test_the_open_loop_ramp_jumps_and_the_law_flies_the_same_roll():
    params = pitcon_model()
    system = PseudoSteady(params, JUMP_ELEVATOR)
    start = trim(system)
    limit = continue_branch(system, start, direction=-1).limit_points[0]
    assert JUMP_AILERON < limit.aileron
    ramp = aileron_ramp(system, start)
    # before the limit point the slow ramp follows the trim branch (quasi-steady) ...
    k = np.searchsorted(ramp.t, 10.0)
    on_branch = trim(system, ramp.w[k, 5], ramp.w[k, :5])
    assert abs(ramp.w[k, 0] - on_branch[0]) < 0.05 * on_branch[0]  # lags the branch by the ramp only
    # ... and past it the state lands on a stable steady state far from the limit point's
    landing = ramp.landing
    assert np.max(np.abs(ramp.w[-1, :5] - landing[:5])) < 1e-3
    assert _unstable(system, landing) == 0
    assert landing[0] - limit.state[0] > 1.0  # rad/s: the jump in roll rate
    # the law, commanded to that roll rate with alpha and beta held, gets there smoothly
    roll = law_roll(params, start, roll_rate_to=landing[0])
    assert abs(roll.x[-1, 0] - landing[0]) < 1e-3 * landing[0]
    assert np.degrees(np.max(np.abs(roll.tracking_error))) < 0.05


@pytest.mark.slow
def test_jumps_cli_writes_the_limit_points(tmp_path):
    path = tmp_path / "out" / "jumps.json"
    run = cli.run("evaluate.py", "jumps", "--no-figures", "--json", path, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    data = json.loads(path.read_text())
    points = data["limit_points"]
    assert len(points) == 16
    first = next(p for p in points if p["elevator"] == -0.008)
    assert abs(first["aileron"] - PITCON_LIMIT_POINTS[-0.008][0]) < 1e-4 and len(first["state"]) == 5
    assert "-0.204973" in run.stdout


@pytest.mark.slow
@pytest.mark.parametrize(
    "extra, culprit",
    [(["--elevator", "5"], "--elevator"), (["--json", "."], "--json"), (["--out", __file__], "--out")],
)
def test_jumps_cli_rejects_bad_arguments_in_one_line(extra, culprit, tmp_path):
    run = cli.run("evaluate.py", "jumps", *extra, cwd=tmp_path)
    assert run.returncode == 2
    assert culprit in run.stderr and len(run.stderr.strip().splitlines()) == 1
    assert run.stdout == ""
