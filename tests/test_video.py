"""Frames and videos: gymnasium's RecordVideo on the env, the suite's side-by-side MP4s, the frame drawer."""

from __future__ import annotations

import gymnasium as gym
import imageio_ffmpeg
import numpy as np
import pytest

import inversion_gym  # noqa: F401
from inversion_gym.envs.maneuver import Trace
from inversion_gym.plotting import nice_limits


def read_video(path) -> tuple[dict, list[np.ndarray]]:
    """Decode an MP4 with ffmpeg (independent of the writers): its metadata and frames."""
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]
    return meta, frames


@pytest.mark.slow
def test_record_video_holds_a_frame_per_step_at_the_agents_rate(tmp_path):
    from gymnasium.wrappers import RecordVideo

    env = gym.make("InversionGym/PhiAlphaBeta-v0", render_mode="rgb_array", duration=1.0, action_repeat=4)
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda _: True, disable_logger=True)
    env.reset(seed=3)
    steps, done = 0, False
    while not done:
        _, _, term, trunc, _ = env.step(np.zeros(3, np.float32))
        steps, done = steps + 1, term or trunc
    env.close()
    assert steps == 50  # 1 s at 50 Hz
    (video,) = (tmp_path / "videos").glob("*.mp4")
    meta, frames = read_video(video)
    assert len(frames) == steps + 1  # the reset's frame and one per step
    assert meta["fps"] == pytest.approx(50.0)
    assert not np.array_equal(frames[1], frames[-1])


@pytest.mark.slow
def test_suite_video_puts_the_methods_side_by_side_in_step(tmp_path):
    from inversion_gym.agents.suite import baseline_method
    from inversion_gym.agents.video import suite_video

    methods = [baseline_method("inversion"), baseline_method("anti_windup+governor")]
    settings = {"task": "phi_alpha_beta", "duration": 1.0, "uncertainty": "uniform", "actuators": "realistic"}
    (written,) = suite_video(methods, settings, [1_000_000], tmp_path, fps=10.0)
    meta, frames = read_video(written["path"])
    assert len(frames) == written["frames"] == 11  # t = 0, 0.1, ..., 1 s
    assert meta["fps"] == pytest.approx(10.0)
    single = gym.make("InversionGym/PhiAlphaBeta-v0", render_mode="rgb_array")
    single.reset(seed=0)
    width = single.render().shape[1]
    assert frames[0].shape[1] >= 2 * width  # two columns (padded to the codec's blocks)
    assert set(written["methods"]) == {"inversion", "anti_windup+governor"}


def test_side_by_side_holds_the_last_frame_of_a_shorter_column():
    from inversion_gym.agents.video import side_by_side

    a = [np.full((2, 2, 3), k, np.uint8) for k in range(5)]
    b = [np.full((2, 3, 3), 100 + k, np.uint8) for k in range(2)]  # departed after 2 frames
    out = side_by_side([a, b])
    assert len(out) == 5 and out[0].shape == (2, 5, 3)
    assert (out[4][:, :2] == 4).all() and (out[4][:, 2:] == 101).all()


def test_nice_limits_cover_the_data_on_the_grid():
    rng = np.random.default_rng(0)
    for _ in range(200):
        data = rng.normal(0, 10.0 ** rng.uniform(-3, 3), 50) + rng.uniform(-50, 50)
        lo, hi = nice_limits(data, floor=0.1)
        assert lo <= data.min() and hi >= data.max() and lo <= -0.1 and hi >= 0.1
        for side in (-lo, hi):
            mantissa = side / 10.0 ** np.floor(np.log10(side))
            assert side == 0.1 or np.isclose(mantissa, [1, 2, 5, 10]).any()


def test_the_trace_keeps_the_most_recent_samples_in_order():
    trace = Trace(maxlen=8, capacity=2)
    rows = [np.arange(20) + 100 * k for k in range(13)]
    for row in rows:
        trace.append((row[0], row[1:8], row[8:11], row[11:14], row[14:17], row[17:20], row[20 % 20]))
    kept = len(trace)
    assert 4 <= kept <= 8
    t, x, u, yc, err, ref, _ = trace.arrays()
    np.testing.assert_array_equal(t, [r[0] for r in rows[-kept:]])
    np.testing.assert_array_equal(ref, [r[17:20] for r in rows[-kept:]])
    assert trace[-1][0] == rows[-1][0]


# ---- the attitude indicator ------------------------------------------------------------------------------
def _angle_of(line: np.ndarray) -> float:
    d = line[-1] - line[0]
    return float(np.arctan2(d[1], d[0]))


@pytest.mark.parametrize("phi_deg", [-75.0, -30.0, 0.0, 20.0, 60.0])
def test_the_indicators_horizon_turns_as_the_pilot_sees_the_earths(phi_deg):
    """At zero pitch the horizon, as seen along the body x axis (screen right = body y, up = -body z), makes
    the angle the earth's east axis makes there: body_to_earth's rotation, independent of the indicator."""
    from inversion_gym.plotting import attitude_indicator, body_to_earth

    phi = np.radians(phi_deg)
    east_in_body = body_to_earth(phi, 0.0).T @ np.array([0.0, 1.0, 0.0])
    seen = np.arctan2(-east_in_body[2], east_in_body[1])
    drawn = _angle_of(attitude_indicator(phi, 0.0, phi, 0.0)["ai_horizon"])
    assert drawn == pytest.approx(seen, abs=1e-12)


@pytest.mark.parametrize("theta_deg", [-25.0, -5.0, 5.0, 30.0])
def test_the_indicators_horizon_lies_below_the_nose_by_its_elevation(theta_deg):
    """Wings level, the horizon lies the nose's elevation (from body_to_earth) below the aircraft symbol, on
    the pitch scale, and the symbol is on the sky side exactly when the nose is above the horizon."""
    from matplotlib.path import Path as MplPath

    from inversion_gym.plotting import INDICATOR_CENTRE, PITCH_SCALE, attitude_indicator, body_to_earth

    theta = np.radians(theta_deg)
    nose = body_to_earth(0.0, theta) @ np.array([1.0, 0.0, 0.0])
    elevation = np.arcsin(-nose[2])
    parts = attitude_indicator(0.0, theta, 0.0, theta)
    assert INDICATOR_CENTRE[1] - parts["ai_horizon"][0, 1] == pytest.approx(PITCH_SCALE * elevation, abs=1e-12)
    in_ground = MplPath(parts["ai_ground"]).contains_point(INDICATOR_CENTRE)
    assert in_ground == (elevation < 0)


@pytest.mark.parametrize("task", ["phi_alpha_beta", "phi_theta_beta", "p_alpha_beta"])
def test_the_commanded_horizon_is_the_actual_one_when_the_outputs_are_on_command(task):
    """A reference equal to the task's outputs (OUTPUT_INDEX) draws the commanded horizon on the actual one;
    a commanded bank 10 deg more turns it by 10 deg where the task commands the bank."""
    from inversion_gym.inversion import OUTPUT_INDEX, task_index
    from inversion_gym.plotting import attitude_indicator, commanded_attitude

    x = np.radians([5.0, 2.0, -1.0, 6.0, 1.0, 35.0, 12.0])
    ref = x[OUTPUT_INDEX[task_index(task)]]
    parts = attitude_indicator(x[5], x[6], *commanded_attitude(task, x, ref))
    np.testing.assert_allclose(parts["ai_horizon_c"], parts["ai_horizon"], atol=1e-12)
    turned = ref.copy()
    turned[0] += np.radians(10.0)
    phi_c, _ = commanded_attitude(task, x, turned)
    expected = 10.0 if task != "p_alpha_beta" else 0.0  # the p task commands the roll rate, not the bank
    assert np.degrees(phi_c - x[5]) == pytest.approx(expected, abs=1e-9)
