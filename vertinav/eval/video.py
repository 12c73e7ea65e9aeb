"""A trial as an mp4: the depth FPV beside a top view of the map with the path so far."""

from __future__ import annotations

from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vertinav.envs.mapviz import plot_map  # noqa: E402


def write_trial_video(path: str | Path, recording, map_name: str, fps: int = 5, max_frames: int = 600,
                      max_depth: float = 6.0):
    """Render ``recording`` (a :class:`~vertinav.eval.recording.FlightRecording`) to ``path`` (mp4)."""
    n = min(len(recording.time), max_frames)
    fig, (ax_fpv, ax_map) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1, 1.6]})
    plot_map(map_name, ax_map, show_starts=False)
    xy = recording.pose[:, :2].numpy()
    (line,) = ax_map.plot([], [], "b-", lw=1.2)
    (dot,) = ax_map.plot([], [], "bo", ms=5)
    img = ax_fpv.imshow(recording.depth[0].numpy(), cmap="viridis_r", vmin=0, vmax=max_depth)
    ax_fpv.axis("off")
    writer = None
    try:
        for i in range(n):
            img.set_data(recording.depth[i].numpy())
            a = int(recording.action[i])
            ax_fpv.set_title(f"t={float(recording.time[i]):6.1f} s  z={float(recording.pose[i, 2]):.2f} m\n"
                             f"{recording.action_names[a]}", fontsize=9)
            line.set_data(xy[: i + 1, 0], xy[: i + 1, 1])
            dot.set_data([xy[i, 0]], [xy[i, 1]])
            fig.canvas.draw()
            frame = np.asarray(fig.canvas.buffer_rgba())[..., :3]
            if writer is None:
                h, w = frame.shape[:2]
                writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
                if not writer.isOpened():
                    raise RuntimeError(f"OpenCV could not open an mp4 writer for {path}")
            writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    finally:
        if writer is not None:
            writer.release()
        plt.close(fig)
    return n
