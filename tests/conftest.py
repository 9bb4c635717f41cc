import math

import numpy as np
import pytest

from inversion_gym.aircraft import load_condition

DEG = math.pi / 180


@pytest.fixture(scope="session")
def cond_I():
    return load_condition("I")


@pytest.fixture(scope="session")
def cond_II():
    return load_condition("II")


def random_states(rng, n):
    """Generic states inside the model's envelope (rad, rad/s)."""
    x = np.empty((n, 7))
    x[:, 0] = rng.uniform(-2.0, 2.0, n)
    x[:, 1:3] = rng.uniform(-0.4, 0.4, (n, 2))
    x[:, 3] = rng.uniform(-5 * DEG, 20 * DEG, n)
    x[:, 4] = rng.uniform(-8 * DEG, 8 * DEG, n)
    x[:, 5] = rng.uniform(-math.pi, math.pi, n)
    x[:, 6] = rng.uniform(-50 * DEG, 50 * DEG, n)
    return x
