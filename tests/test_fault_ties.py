"""bench/fault_ties.py: a departure's record agrees with the suite's own record of the same flight."""

import importlib.util
from pathlib import Path

import numpy as np
from inversion_gym.agents.suite import baseline_method, run_method

_PATH = Path(__file__).resolve().parents[1] / "bench" / "fault_ties.py"
_SPEC = importlib.util.spec_from_file_location("fault_ties", _PATH)
ties = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(ties)

SETTINGS = {"task": "phi_alpha_beta", "uncertainty": "uniform", "spread": 0.3, "actuators": "ideal"}


def test_a_departure_is_recorded_as_the_suite_flew_it():
    """Draw 1,000,036 departs at the theta limit with ideal actuators; the record's largest deflections and
    end time are those of the env's own episode summary (info max_abs_u_deg, samples at 200 Hz), and a
    draw that completes is not recorded."""
    rows = ties.departures("anti_windup+governor", None, SETTINGS, [1_000_035, 1_000_036])
    assert [r["seed"] for r in rows] == [1_000_036] and rows[0]["termination"] == "theta_limit"
    suite = run_method(baseline_method("anti_windup+governor"), SETTINGS, [1_000_036])[0]
    np.testing.assert_allclose(rows[0]["max_abs_u_deg"], suite.max_abs_u, atol=1e-3)
    assert abs(rows[0]["t_s"] - suite.samples * 0.005) <= 0.005
