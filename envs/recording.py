"""Writing rendered frames as a GIF or MP4 (the episode loop itself is ``agents.rollout``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np


def write_frames(frames: Sequence[np.ndarray], out: str | Path, fps: int) -> Path:
    """Write RGB frames (``env.render()`` of ``render_mode="rgb_array"``) to ``out``.

    Args:
        frames: (H, W, 3) uint8 arrays.
        out: ``.gif`` (looping) or ``.mp4`` (needs imageio's ffmpeg plugin).
        fps: frames per second.

    Returns:
        The written path.
    """
    import imageio.v2 as imageio

    if not frames:
        raise ValueError("no frames to write")
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        imageio.mimsave(path, list(frames), duration=1000.0 / max(int(fps), 1), loop=0)
    else:
        imageio.mimsave(path, list(frames), fps=max(int(fps), 1))
    return path
