"""The first steps of a fresh install (``jit.Tiered``): the kernels the env calls from Python run as plain
Python while a background process compiles them, and give the compiled kernels' numbers bit for bit."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from numba import njit

from inversion_gym import jit
from inversion_gym.envs import ManeuverEnv
from inversion_gym.envs import kernel as env_kernel

REALISTIC = dict(uncertainty="uniform", spread=0.3, actuators="realistic")
#: Every stage of the kernels: each task and the sequence, every saturation option, turbulence, sensors,
#: each fault type, the residual gate, the incremental base, the observed mismatch and command, direct actions,
#: a delay.
CONFIGS = [
    {},
    {**REALISTIC, "task": "phi_theta_beta", "saturation": "anti_windup+allocation"},
    {**REALISTIC, "task": "p_alpha_beta", "saturation": "allocation", "clip_command": True},
    {**REALISTIC, "saturation": "anti_windup+governor+attitude+reconfigure", "fault": "floating:elevator:1"},
    {**REALISTIC, "turbulence": "moderate", "sensor_noise": "typical", "observe_mismatch": True},
    {**REALISTIC, "fault": "stuck:aileron:0.5", "residual_gate_deg_s2": [1.0, 5.0], "observe_mismatch": True},
    {**REALISTIC, "fault": "loss_of_effectiveness:rudder:0.5:0.3", "action_repeat": 4},
    {**REALISTIC, "sensor_noise": "typical", "incremental_deg": [20, 20, 20], "residual_gate_deg_s2": [1.0, 5.0]},
    {**REALISTIC, "action_mode": "direct", "turbulence": "severe", "delay_steps": 2},
    {**REALISTIC, "sequence": "random", "duration": 6.0, "saturation": "anti_windup+governor"},
    {**REALISTIC, "sequence": "random", "duration": 6.0, "sensor_noise": "typical", "observe_command": True},
]


def _flight(config: dict, seed: int, steps: int, dtype) -> list:
    env = ManeuverEnv(**config)
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    record = [obs, info["u_inv"], env.state]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1.5, 1.5, 3).astype(dtype))
        record += [obs, np.array([reward]), info["u_applied"], info["tracking_error_deg"], env.state]
        if terminated or truncated:
            break
    return record


def _interpreting(monkeypatch):
    monkeypatch.setattr(env_kernel.BACKGROUND, "compiling", lambda: True)
    for tiered in env_kernel.TIERED.values():
        monkeypatch.setattr(tiered, "_compiled", False)


@pytest.mark.parametrize("config", CONFIGS, ids=[str(i) for i in range(len(CONFIGS))])
def test_the_interpreted_kernels_give_the_compiled_numbers_bit_for_bit(config, monkeypatch):
    for seed, dtype in ((3, np.float32), (4, np.float64)):
        compiled = _flight(config, seed, 120, dtype)
        with monkeypatch.context() as m:
            _interpreting(m)
            plain = _flight(config, seed, 120, dtype)
        assert len(plain) == len(compiled)
        for a, b in zip(plain, compiled, strict=True):
            np.testing.assert_array_equal(a, b)


def test_the_interpreted_kernels_ran_where_forced(monkeypatch):
    """The test above compares two runs, not one run twice: the interpreted one calls the plain-Python
    functions (a fault planted in one shows in the flight)."""
    _interpreting(monkeypatch)
    function = jit.interpreted(env_kernel.step_single)
    calls = []
    monkeypatch.setitem(jit._interpreted, env_kernel.step_single, lambda *a: calls.append(1) or function(*a))
    _flight({}, 0, 3, np.float32)
    assert len(calls) == 3


def test_an_interpreter_error_falls_back_to_the_compiled_kernel_on_restored_arguments():
    @njit(error_model="numpy")
    def half_and_root(a):
        a[0] = a[0] / 2.0
        a[1] = math.sqrt(a[1])  # numba: NaN; the interpreter: a ValueError
        return a[1]

    class Always:
        def compiling(self):
            return True

    tiered = jit.Tiered(half_and_root, Always())
    a = np.array([8.0, -1.0])
    assert math.isnan(tiered(a))
    assert a[0] == 4.0 and math.isnan(a[1])  # halved once: the interpreter's half was restored
    b = np.array([8.0, 4.0])
    assert tiered(b) == 2.0 and b[0] == 4.0 and tiered._compiled


def test_float32_arguments_promoted_as_numba_reads_them():
    @njit
    def square_sum(a):
        total = 0.0
        for i in range(a.shape[0]):
            ai = max(a[i], -1.0)
            total += ai * ai
        return total

    class Always:
        def compiling(self):
            return True

    a = np.array([0.1, 0.7, 0.3], np.float32)
    assert jit.Tiered(square_sum, Always(), promote=(0,))(a) == square_sum(a)
    assert float(jit.interpreted(square_sum)(a)) != square_sum(a)  # float32 arithmetic in plain Python


FRESH = """
import time, numpy as np, gymnasium as gym, inversion_gym
from inversion_gym.envs import kernel
t0 = time.perf_counter()
env = gym.make("InversionGym/PhiAlphaBeta-v0")
env.reset(seed=5)
first = [env.step(np.full(3, 0.1, np.float32))[0] for _ in range(3)]
took = time.perf_counter() - t0
background = kernel.BACKGROUND._process
interpreted = background is not None and not kernel.step_single.overloads
background.wait()
env.reset(seed=5)
again = [env.step(np.full(3, 0.1, np.float32))[0] for _ in range(3)]
print(interpreted, background.returncode, bool(kernel.step_single.overloads), np.array_equal(first, again), took)
"""


@pytest.mark.slow
def test_a_fresh_install_flies_at_once_and_compiles_in_the_background(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    env.pop(jit.BACKGROUND_ENV, None)
    out = subprocess.run([sys.executable, "-c", FRESH], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    interpreted, code, compiled, same, took = out.stdout.split()
    assert (interpreted, code, compiled, same) == ("True", "0", "True", "True")
    assert list(tmp_path.rglob("kernel.step_single-*.nbi"))  # the compiled kernels are in the cache
    # and a second process finds them there: nothing to compile, no background process
    again = "from inversion_gym.envs import kernel, ManeuverEnv; e = ManeuverEnv(); e.reset(seed=0); "
    again += "print(kernel.BACKGROUND._process is None and bool(kernel.step_single.overloads) is False)"
    out = subprocess.run([sys.executable, "-c", again], env=env, capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["True"], out.stderr


def test_the_background_compile_is_announced_on_a_terminal_and_started_once(monkeypatch):
    import io

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(jit, "is_cold", lambda dispatcher: True)
    monkeypatch.setattr(jit.sys, "stderr", Terminal())
    monkeypatch.delenv(jit.BACKGROUND_ENV, raising=False)
    background = jit.BackgroundCompile("this", env_kernel.step_single)  # a module that prints and ends
    background.compiling()
    assert "compiling the env's numba kernels in a background process" in jit.sys.stderr.getvalue()
    assert background._process is None or background._process.wait(timeout=60) == 0
    assert not background.compiling() and background._process is None
    assert not background.compiling() and background._process is None  # looked once: never started again
    monkeypatch.setenv(jit.BACKGROUND_ENV, "0")
    off = jit.BackgroundCompile("this", env_kernel.step_single)
    assert not off.compiling() and off._process is None
