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
