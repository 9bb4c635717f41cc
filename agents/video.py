"""Videos of held-out episodes: every method of a suite flies the same draw, side by side, in one MP4.

Each method flies a single ``ManeuverEnv`` with ``render_mode="rgb_array"`` (the env's frames: time
histories beside the aircraft) on the suite's settings plus its own interface; a frame is taken every
``1 / fps`` seconds of flight, so that methods flown at different agent rates stay in step. A method whose
episode ends early (a departure) holds its last frame. Frames are encoded with imageio-ffmpeg (H.264,
its bundled ffmpeg binary: nothing downloads at run time).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from inversion_gym.envs import ManeuverEnv
from inversion_gym.inversion import tracked_slots

from .suite import Method, scored_task

__all__ = ["episode_frames", "label_frame", "side_by_side", "write_mp4", "suite_video"]

#: Frames are padded to multiples of this (H.264's macro blocks), white.
MACRO_BLOCK = 16


def episode_frames(method: Method, suite_kwargs: dict, seed: int, fps: float) -> tuple[list[np.ndarray], dict]:
    """Fly one episode of ``method`` on draw ``seed``; its frames every ``1 / fps`` s (the first sample and
    the last included) and the last info."""
    env = ManeuverEnv(render_mode="rgb_array", **{**method.env_kwargs, **suite_kwargs})
    step = env.config.control_dt * env.config.action_repeat
    every = 1.0 / fps
    obs, info = env.reset(seed=seed)
    frames, next_at, done = [env.render()], every, False
    while not done:
        action = np.asarray(method.predict(obs[None]), dtype=np.float32).reshape(3)
        obs, _, term, trunc, info = env.step(action)
        done = term or trunc
        if info["t"] >= next_at - 0.5 * step or done:
            frames.append(env.render())
            next_at += every
    env.close()
    return frames, info


def label_frame(frame: np.ndarray, text: str) -> np.ndarray:
    """The frame under a white band that names the method."""
    from PIL import Image, ImageDraw

    band = Image.new("RGB", (frame.shape[1], 22), "white")
    ImageDraw.Draw(band).text((8, 4), text, fill="black")
    return np.concatenate([np.asarray(band), frame], axis=0)


def side_by_side(columns: list[list[np.ndarray]]) -> list[np.ndarray]:
    """Frame t of every column next to each other; a shorter column holds its last frame."""
    n = max(len(c) for c in columns)
    return [np.concatenate([c[min(k, len(c) - 1)] for c in columns], axis=1) for k in range(n)]


def _padded(frame: np.ndarray) -> np.ndarray:
    h, w = frame.shape[:2]
    ph, pw = -h % MACRO_BLOCK, -w % MACRO_BLOCK
    if ph == pw == 0:
        return frame
    return np.pad(frame, ((0, ph), (0, pw), (0, 0)), constant_values=255)


def write_mp4(path: Path, frames: list[np.ndarray], fps: float) -> None:
    """Encode RGB frames (all the same shape) to an H.264 MP4."""
    import imageio_ffmpeg

    first = _padded(frames[0])
    writer = imageio_ffmpeg.write_frames(
        str(path), (first.shape[1], first.shape[0]), fps=fps, codec="libx264", macro_block_size=1, quality=7
    )
    writer.send(None)
    try:
        for frame in frames:
            writer.send(np.ascontiguousarray(_padded(frame)))
    finally:
        writer.close()


def suite_video(methods: list[Method], suite_kwargs: dict, seeds: list[int], folder: Path, fps: float) -> list[dict]:
    """One MP4 per seed in ``folder``, every method side by side; per video its path, frame count and each
    method's episode RMS and termination."""
    folder.mkdir(parents=True, exist_ok=True)
    task = scored_task(suite_kwargs)  # "sequence" pools every phase's tracked angles (the env's own RMS)
    written = []
    for seed in seeds:
        columns, outcome = [], {}
        for method in methods:
            frames, info = episode_frames(method, suite_kwargs, seed, fps)
            if task == "sequence":
                rms = float(info["rms_error_deg"])
            else:
                rms = float(np.sqrt(np.mean(np.asarray(info["rms_error_deg_per_output"])[tracked_slots(task)] ** 2)))
            end = info["termination"]
            text = f"{method.name}, draw {seed}: RMS {rms:.3g} deg, {end}"
            columns.append([label_frame(f, text) for f in frames])
            outcome[method.name] = {"rms_error_deg": rms, "termination": end}
        frames = side_by_side(columns)
        path = folder / f"{task}_seed{seed}.mp4"
        write_mp4(path, frames, fps)
        written.append({"path": str(path), "frames": len(frames), "methods": outcome})
    return written
