"""The actuators' lag compensation (the env's ``lag_compensation``; ``compensated+NAME`` methods)."""

import math

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from inversion_gym.agents.suite import COMPENSATED, LAG_COMPENSATION, NON_LEARNED, non_learned_method

from inversion_gym.envs.maneuver import ManeuverEnv
from inversion_gym.envs.vector import ManeuverVectorEnv

AUTHORITY = {"phi": (-180.0, 180.0), "lambda_c": (1.0, 1.5)}
KW = dict(uncertainty="uniform", spread=0.3, clip_command=True, envelope=AUTHORITY, saturation="anti_windup+governor")


def _vector(n, **kw):
    return ManeuverVectorEnv(n, autoreset_mode=AutoresetMode.DISABLED, **{**KW, **kw})


def test_full_compensation_of_fast_actuators_flies_the_ideal_actuators():
    """lambda = 1 with rate limits the maneuver never reaches: each surface reaches the law's command at the
    same sample (the inverse of the first-order lag is exact), so the aircraft flies as with ideal actuators,
    which follow the command; without the compensation the lag shows."""
    n, seeds = 6, list(range(40, 46))
    fast = dict(actuators="realistic", rate_limits_deg_s=(2000.0, 2000.0, 2000.0))
    ideal = _vector(n, actuators="ideal")
    compensated = _vector(n, lag_compensation=1.0, **fast)
    lagging = _vector(n, **fast)
    for env in (ideal, compensated, lagging):
        env.reset(seed=seeds)
    zero = np.zeros((n, 3), np.float32)
    gap = 0.0
    for _ in range(400):
        _, _, term, trunc, info_ideal = ideal.step(zero)
        _, _, _, _, info_comp = compensated.step(zero)
        _, _, _, _, info_lag = lagging.step(zero)
        np.testing.assert_allclose(info_comp["u_applied"], info_ideal["u_applied"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(compensated.states, ideal.states, rtol=0, atol=1e-8)
        gap = max(gap, float(np.max(np.abs(info_lag["u_applied"] - info_ideal["u_applied"]))))
        assert not (term.any() or trunc.any())
    assert math.degrees(gap) > 0.05  # the lagging surfaces differ from the command


def test_a_surface_closes_the_share_lambda_of_its_gap_each_sample():
    """With lambda = 0.4 (and rate limits not reached) every sample moves each surface by 0.4 of its gap to
    the law's command: applied_k - applied_(k-1) = 0.4 (u_inv_k - applied_(k-1))."""
    env = ManeuverEnv(**KW, actuators="realistic", lag_compensation=0.4, rate_limits_deg_s=(2000.0,) * 3)
    env.reset(seed=7)
    before = np.zeros(3)
    for _ in range(300):
        _, _, _, _, info = env.step(np.zeros(3, np.float32))
        np.testing.assert_allclose(info["u_applied"] - before, 0.4 * (info["u_inv"] - before), rtol=0, atol=1e-12)
        before = np.asarray(info["u_applied"], dtype=float).copy()


def test_the_compensated_expert_beats_the_lagging_one_within_authority():
    """The incremental expert on the hedged law, realistic actuators, ten draws within authority (still
    air): the compensation at LAG_COMPENSATION cuts the mean episode RMS by more than a third (measured on
    the benchmark's validation draws: 0.0147 deg to 0.0056 at lambda 0.3)."""
    from inversion_gym.agents.suite import run_method

    name = "incremental+anti_windup+governor"
    suite = {**KW, "actuators": "realistic"}
    suite.pop("saturation")
    seeds = list(range(950_000, 950_010))
    rms = {}
    for method in (non_learned_method(name), non_learned_method(COMPENSATED + name)):
        records = run_method(method, suite, seeds)
        rms[method.name] = np.mean([r.rms_tracked for r in records])
    assert rms[COMPENSATED + name] < (2 / 3) * rms[name]


def test_compensated_methods_are_named_and_checked():
    assert COMPENSATED + "incremental+anti_windup+allocation" in NON_LEARNED
    method = non_learned_method(COMPENSATED + "anti_windup+governor")
    assert method.env_kwargs == {"saturation": "anti_windup+governor", "lag_compensation": LAG_COMPENSATION}
    with pytest.raises(ValueError, match="unknown non-learned method 'compensated\\+compensated\\+inversion'"):
        non_learned_method(COMPENSATED + COMPENSATED + "inversion")
    with pytest.raises(ValueError, match="unknown non-learned method 'compensated\\+pid'"):
        non_learned_method(COMPENSATED + "pid")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"lag_compensation": 0.0}, "lag_compensation must lie in \\(0, 1\\], got 0.0"),
        ({"lag_compensation": 1.5}, "lag_compensation must lie in \\(0, 1\\], got 1.5"),
        ({"lag_compensation": "fast"}, "lag_compensation must be a finite number"),
        ({"lag_compensation": 0.5, "action_mode": "direct"}, "lag_compensation applies to action_mode='residual'"),
    ],
)
def test_bad_lag_compensation_is_one_line_naming_it(kwargs, message):
    with pytest.raises(ValueError, match=message) as err:
        ManeuverEnv(actuators="realistic", **kwargs)
    assert "\n" not in str(err.value)


def _row(rms, departed):
    return {
        "episode_rms_deg": rms,
        "departed": departed,
        "departures": sum(departed),
        "episodes": len(rms),
        "mean_episode_rms_error_deg": float(np.mean(rms)),
    }


def test_the_compensation_table_pools_each_pair_over_the_cells():
    """A hand-made board: per-draw ratios 0.5, 0.25 (clean; the third draw departed with the twin) and 2, 1
    (real; the first departed compensated): median 0.75, geometric mean (0.5 0.25 2 1)^(1/4)."""
    from inversion_gym.agents.report import compensation_pairs, compensation_table

    law, comp = "anti_windup+governor", COMPENSATED + "anti_windup+governor"
    cells = [
        {
            "task": "p_alpha_beta",
            "condition": "clean",
            "methods": {
                law: _row([2.0, 4.0, 9.0], [False, False, True]),
                comp: _row([1.0, 1.0, 3.0], [False, False, False]),
            },
        },
        {
            "task": "p_alpha_beta",
            "condition": "real",
            "methods": {
                law: _row([1.0, 1.0, 1.0], [False, False, False]),
                comp: _row([9.0, 2.0, 1.0], [True, False, False]),
            },
        },
    ]
    results = {
        "methods": {law: {}, comp: {}},
        "cells": cells,
        "aggregates": {"tasks": {"p_alpha_beta": {}}},
        "seed": 1,
        "episodes": 3,
    }
    (pair,) = compensation_pairs(results, "p_alpha_beta")
    assert pair["law"] == law and pair["departures"] == 1 and pair["compensated_departures"] == 1
    assert pair["draws"] == 6 and pair["cells_lower"] == 1 and pair["cells"] == 2
    assert pair["median_ratio"] == pytest.approx(0.75)
    assert pair["geometric_mean_ratio"] == pytest.approx((0.5 * 0.25 * 2.0 * 1.0) ** 0.25)
    row = compensation_table(results, results).splitlines()[2]
    assert row.startswith(f"| p_alpha_beta | {law} | 1 (1) of 6 | 0.750, 0.707 | 1 of 2 | 1 (1) of 6 |")


def test_protocol_v2_is_v1_with_the_compensated_rows():
    """Version 2 flies version 1's cells, draws, ceiling and scoring; its non-learned rows are version 1's and
    six compensated twins of them."""
    from inversion_gym.agents.benchmark import LATEST_PROTOCOL, load_protocol

    v1, v2 = load_protocol("v1"), load_protocol("v2")
    assert LATEST_PROTOCOL == "v5" and v1.digest != v2.digest
    for field in ("common", "tasks", "conditions", "draws", "ceiling", "scoring"):
        assert getattr(v2, field) == getattr(v1, field), field
    assert v2.non_learned[: len(v1.non_learned)] == v1.non_learned
    added = v2.non_learned[len(v1.non_learned) :]
    assert len(added) == 6 and all(n.startswith(COMPENSATED) and n[len(COMPENSATED) :] in v1.non_learned for n in added)


def test_each_compensated_recipe_is_its_incremental_recipe_with_the_compensation():
    """Each compensated agent's recipe trains on its registered id with the id's settings, and differs from
    the uncompensated recipe of its task only in the compensation (and the run's length)."""
    from pathlib import Path

    import yaml

    import inversion_gym

    hyperparams = Path(__file__).resolve().parents[1] / "agents" / "hyperparams"
    assert len(inversion_gym.COMPENSATED_AGENTS) == len(inversion_gym.INCREMENTAL_AGENTS) == 3
    for env_id, kwargs in inversion_gym.COMPENSATED_AGENTS.items():
        recipes = [p for p in hyperparams.glob("sac_compensated_incremental_*.yml") if env_id in p.read_text()]
        (recipe,) = [p for p in recipes if not p.stem.endswith("_short")]
        entry = yaml.safe_load(recipe.read_text())[env_id]
        assert entry["env_kwargs"] == kwargs and kwargs["lag_compensation"] == LAG_COMPENSATION
        plain_id = env_id.replace("CompensatedIncremental", "Incremental")
        plain_file = hyperparams / recipe.name.replace("sac_compensated_incremental_", "sac_incremental_")
        plain = yaml.safe_load(plain_file.read_text())[plain_id]
        assert {k: v for k, v in kwargs.items() if k != "lag_compensation"} == plain["env_kwargs"]
        assert {k: v for k, v in entry.items() if k not in ("env_kwargs", "n_timesteps")} == {
            k: v for k, v in plain.items() if k not in ("env_kwargs", "n_timesteps")
        }


def test_the_incremental_expert_takes_no_base_correction_or_compensation_from_an_agent():
    """Flown with a compensated incremental agent's settings, the expert named ``incremental`` adds its own
    correction once and is not compensated (its compensated twin is ``compensated+incremental``)."""
    from inversion_gym.agents.suite import incremental_method

    import inversion_gym

    kwargs = inversion_gym.COMPENSATED_AGENTS["InversionGym/PAlphaBetaCompensatedIncrementalReconfigureResidual-v0"]
    method = incremental_method(kwargs)
    assert method.name == "incremental"
    for key in ("incremental_deg", "incremental_hold", "lag_compensation"):
        assert key not in method.env_kwargs, key
    assert method.env_kwargs["saturation"] == kwargs["saturation"]  # the agent's law is kept
    assert non_learned_method(COMPENSATED + "incremental").env_kwargs["lag_compensation"] == LAG_COMPENSATION


def test_the_suite_flies_a_compensated_row_as_a_plain_gym_loop_does(tmp_path):
    """``evaluate.py suite --baseline compensated+anti_windup+allocation`` names the benchmark's row, and each
    of its held-out episodes scores what ``gym.make`` of the task with the same settings, a zero action and
    the same seed scores (the env's own ``rms_error_deg`` at the episode's end)."""
    import json

    import gymnasium as gym
    from inversion_gym.agents.cli import evaluate_main

    import inversion_gym  # noqa: F401  (registers the ids)

    name, out = COMPENSATED + "anti_windup+allocation", tmp_path / "suite.json"
    argv = ["suite", "--baseline", name, "--episodes", "3", "--no-plots", "--json", str(out)]
    assert evaluate_main(argv) == 0
    row = json.loads(out.read_text())["methods"][name]
    env = gym.make(
        "InversionGym/PhiAlphaBeta-v0",
        uncertainty="uniform",
        spread=0.3,
        actuators="realistic",
        saturation="anti_windup+allocation",
        lag_compensation=LAG_COMPENSATION,
    )
    rms = []
    for seed in range(1_000_000, 1_000_003):
        env.reset(seed=seed)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
            done = terminated or truncated
        assert not terminated
        rms.append(info["rms_error_deg"])
    assert row["episodes"] == 3 and row["departures"] == 0
    assert row["mean_episode_rms_error_deg"] == pytest.approx(float(np.mean(rms)), rel=1e-9)


def test_protocol_v3_is_v2_with_a_filtered_twin_of_each_row():
    """Version 3 flies version 2's cells, draws, ceiling and scoring; its non-learned rows are version 2's and
    the filtered twin of each."""
    from inversion_gym.agents.benchmark import load_protocol
    from inversion_gym.agents.suite import FILTERED

    v2, v3 = load_protocol("v2"), load_protocol("v3")
    assert v2.digest != v3.digest
    for field in ("common", "tasks", "conditions", "draws", "ceiling", "scoring"):
        assert getattr(v3, field) == getattr(v2, field), field
    assert v3.non_learned == (*v2.non_learned, *(FILTERED + n for n in v2.non_learned))


def test_protocol_v4_is_v3_with_the_agents_held_bases():
    """Version 4 flies version 3's cells, draws, ceiling, scoring and rows, and the held incremental correction
    on the three anti-windup laws of the rows, each plain, compensated, filtered and both; among them every
    incremental agent's base (``base_method_name`` of its settings)."""
    from inversion_gym.agents.benchmark import load_protocol
    from inversion_gym.agents.suite import FILTERED, HELD
    from inversion_gym.agents.validation import base_method_name

    import inversion_gym

    v3, v4 = load_protocol("v3"), load_protocol("v4")
    assert v3.digest != v4.digest
    for field in ("common", "tasks", "conditions", "draws", "ceiling", "scoring"):
        assert getattr(v4, field) == getattr(v3, field), field
    assert v4.non_learned[: len(v3.non_learned)] == v3.non_learned
    added = v4.non_learned[len(v3.non_learned) :]
    held = [f"{HELD}incremental+{law}" for law in v3.non_learned if law.startswith("anti_windup+")]
    assert set(added) == {p + h for p in ("", COMPENSATED, FILTERED, FILTERED + COMPENSATED) for h in held}
    assert len(added) == 12
    for env_id in (*inversion_gym.COMPENSATED_AGENTS, *inversion_gym.FILTERED_AGENTS):
        assert base_method_name(inversion_gym.AGENT_ENV_IDS[env_id]) in v4.non_learned, env_id
