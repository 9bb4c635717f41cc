"""rl_zoo3 itself trains and replays the env (its own train and enjoy, the env registered by
``--gym-packages inversion_gym``), and ``evaluate.py enjoy`` takes rl_zoo3's flags for the run it made."""

import subprocess
import sys

import pytest

from tests import cli

ENV = "InversionGym/PhiAlphaBeta-v0"
CONF = f"""{ENV}:
  n_timesteps: 300
  policy: MlpPolicy
  learning_starts: 100
  batch_size: 32
  policy_kwargs: "dict(net_arch=[32, 32])"
"""


def _zoo(module, *args, cwd):
    command = [sys.executable, "-m", f"rl_zoo3.{module}", "--algo", "sac", "--env", ENV, "--gym-packages"]
    proc = subprocess.run([*command, "inversion_gym", *args], cwd=cwd, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


@pytest.mark.slow
def test_rl_zoo3_trains_and_enjoys_the_env_and_enjoy_takes_its_flags(tmp_path):
    (tmp_path / "zoo.yml").write_text(CONF)
    train = _zoo(
        "train",
        "-conf",
        "zoo.yml",
        "-f",
        "logs",
        "--eval-freq",
        "200",
        "--eval-episodes",
        "2",
        "--n-eval-envs",
        "1",
        "--seed",
        "0",
        cwd=tmp_path,
    )
    run = tmp_path / "logs" / "sac" / "InversionGym-PhiAlphaBeta-v0_1"
    assert (run / "InversionGym-PhiAlphaBeta-v0.zip").is_file() and (run / "best_model.zip").is_file()
    assert "Saving to" in train.stdout
    enjoy = _zoo("enjoy", "-f", "logs", "--exp-id", "1", "-n", "300", "--no-render", "--load-best", cwd=tmp_path)
    assert "Loading" in enjoy.stdout and "best_model.zip" in enjoy.stdout
    # the project's enjoy, named the rl_zoo3 way
    proc = cli.run(
        "evaluate.py",
        "enjoy",
        "--algo",
        "sac",
        "--env",
        ENV,
        "-f",
        "logs",
        "--exp-id",
        "1",
        "--load-best",
        "--episodes",
        "1",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert "best_model.zip on its own env" in proc.stdout and "| 0 | 1000000 |" in proc.stdout
    latest = cli.run(
        "evaluate.py", "enjoy", "--algo", "sac", "--env", ENV, "-f", "logs", "--episodes", "1", cwd=tmp_path
    )
    assert latest.returncode == 0 and "InversionGym-PhiAlphaBeta-v0.zip on its own env" in latest.stdout
    missing = cli.run("evaluate.py", "enjoy", "--algo", "sac", "--env", ENV, "-f", "elsewhere", cwd=tmp_path)
    assert missing.returncode == 2 and "no run folder" in missing.stderr
