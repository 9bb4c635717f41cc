"""Writes still_air_trajectories.npz: full trajectories of the env in still air with perfect sensors, recorded
before turbulence and sensor noise existed, so that a test can check that ``turbulence="none"`` (the
default) flies exactly these, bit for bit.

    python tests/data/still_air_trajectories.py
"""

from pathlib import Path

import gymnasium as gym
import numpy as np

import inversion_gym  # noqa: F401

CONFIGS = {
    "default_uniform_realistic": dict(uncertainty="uniform", actuators="realistic"),
    # the governor as recorded, before its catch-up (``Saturation.governor_catch_up``) existed
    "governed": dict(
        uncertainty="uniform",
        actuators="realistic",
        saturation={"anti_windup": True, "governor": True, "governor_catch_up": 0.0},
    ),
    "p_task_gated": dict(
        task="p_alpha_beta", uncertainty="uniform", observe_mismatch=True, residual_gate_deg_s2=(1.0, 5.0)
    ),
    "theta_task_delayed": dict(task="phi_theta_beta", uncertainty="paper", delay_steps=2, substeps=2, action_repeat=2),
}
STEPS = 300


def record(kwargs: dict, seed: int = 7) -> dict:
    env = gym.make("InversionGym/Maneuver-v0", **kwargs)
    obs, _ = env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, (STEPS, 3)).astype(np.float32)
    rows = {"obs": [obs], "reward": [], "u_applied": []}
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        rows["obs"].append(obs)
        rows["reward"].append(reward)
        rows["u_applied"].append(info["u_applied"])
        if terminated or truncated:
            break
    return {k: np.asarray(v) for k, v in rows.items()}


if __name__ == "__main__":
    out = {}
    for name, kwargs in CONFIGS.items():
        for key, value in record(kwargs).items():
            out[f"{name}/{key}"] = value
    np.savez_compressed(Path(__file__).with_suffix(".npz"), **out)
