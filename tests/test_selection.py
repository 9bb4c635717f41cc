"""Checkpoint selection on validation draws (agents.selection): which checkpoints may be picked, and the
pick of a run."""

import pytest
from inversion_gym.agents import selection as select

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


@pytest.mark.slow
def test_a_runs_pick_is_the_best_admissible_checkpoint_on_the_validation_draws(tmp_path):
    """On a run of two checkpoints, the zero-initialised one flies the baseline law exactly (so it is left
    out), the record is written as selection.json, and the pick is the lowest pooled error among the
    admissible checkpoints (the lowest overall, flagged, if none is)."""
    import json

    import torch
    from inversion_gym.agents.residual import ALGOS, zero_init_actor
    from inversion_gym.agents.zips import META_KEY

    from inversion_gym.envs.sb3 import make_sb3_vec_env

    kwargs = {"task": "phi_theta_beta", "duration": 1.0}
    model = ALGOS["sac"](
        "MlpPolicy", make_sb3_vec_env("InversionGym/Maneuver-v0", **kwargs), policy_kwargs={"net_arch": [8]}
    )
    zero_init_actor(model)
    setattr(model, META_KEY, {"algo": "sac", "env_id": "InversionGym/Maneuver-v0", "env_kwargs": kwargs})
    model.save(tmp_path / "pretrained.zip")
    with torch.no_grad():
        model.actor.mu.bias.fill_(0.01)  # a small constant residual: an agent unlike the law
    model.save(tmp_path / "rl_model_100_steps.zip")
    record = select.select_checkpoint(tmp_path, episodes=2, report=lambda line: None)
    rows = record["rows"]
    assert rows["pretrained.zip"] == rows["inversion"] != rows["rl_model_100_steps.zip"]
    assert json.loads((tmp_path / "selection.json").read_text()) == record
    ok = [k for k in ("pretrained.zip", "rl_model_100_steps.zip") if select.admissible(rows[k], rows["inversion"])]
    assert record["selected_meets_constraints"] == bool(ok)
    pool = ok or ["pretrained.zip", "rl_model_100_steps.zip"]
    assert record["selected"] == min(pool, key=lambda k: rows[k]["rms"])
    assert record["settings"]["task"] == "phi_theta_beta"
