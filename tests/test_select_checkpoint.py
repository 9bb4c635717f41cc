"""bench/select_checkpoint.py's rule for which checkpoints may be picked."""

import importlib.util
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[1] / "bench" / "select_checkpoint.py"
_SPEC = importlib.util.spec_from_file_location("select_checkpoint", _PATH)
select = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(select)

BASE = {"rms": 0.129, "mean_episode_rms": 0.073, "departures": 1, "nominal_rms": 0.0679}
PAPER_DISTURBED = {"rms": 0.656, "mean_episode_rms": 0.3, "departures": 2, "nominal_rms": 0.3}


def row(rms=0.11, departures=1, nominal=0.0679):
    return {"rms": rms, "mean_episode_rms": rms / 2, "departures": departures, "nominal_rms": nominal}


@pytest.mark.parametrize(
    "candidate, ok",
    [
        (row(), True),
        (row(rms=0.5), True),  # a worse error is allowed: the pick minimises it among the admissible
        (dict(BASE), False),  # flies the baseline exactly: not an agent
        (row(departures=2), False),
        (row(nominal=0.0679 * 1.06), False),
        (row(nominal=0.0679 * 1.04), True),
    ],
)
def test_admissible_in_still_air(candidate, ok):
    assert select.admissible(candidate, BASE) is ok


@pytest.mark.parametrize(
    "disturbed, ok",
    [
        ({"rms": 0.5, "departures": 2}, True),
        ({"rms": 0.5, "departures": 3}, False),  # departs more often than the paper's law under disturbances
        ({"rms": 0.656, "departures": 0}, False),  # not below the paper's law there
        ({"rms": 5.0, "departures": 14}, False),
    ],
)
def test_admissible_under_disturbances(disturbed, ok):
    assert select.admissible(row(), BASE, disturbed, PAPER_DISTURBED) is ok
