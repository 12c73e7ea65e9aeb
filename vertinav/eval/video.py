"""A trial as an mp4: the depth FPV beside a top view of the map with the path so far."""

from __future__ import annotations

from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vertinav.envs.mapviz import plot_map  # noqa: E402


def write_trial_video(path: str | Path, flight: dict, map_name: str, fps: int = 5, max_frames: int = 600,
                      max_depth: float = 6.0):
    """Render a recorded flight (as :func:`~vertinav.deploy.recording.read_flight` returns it) to ``path`` (mp4).

    One video frame per depth frame; the pose and the action shown are the ones
    recorded at the same stamp (the last one before it when a stamp has none).
    """
    depth, stamps = flight["depth"], flight["depth_stamps_ns"]
    n = min(len(depth), max_frames)
    if n == 0:
        raise ValueError(f"{flight.get('path', 'the recording')} has no depth frames to render")
    names = flight["metadata"].get("action_names") or []

    def at(key, i):  # the last sample of `key` at or before depth frame i
        k = int(np.searchsorted(flight[key + "_stamps_ns"], stamps[i], side="right")) - 1
        return flight[key][k] if k >= 0 else None

    fig, (ax_fpv, ax_map) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1, 1.6]})
    plot_map(map_name, ax_map, show_starts=False)
    xy = np.array([p[:2] if p is not None else (np.nan, np.nan) for p in (at("pose", i) for i in range(n))])
    (line,) = ax_map.plot([], [], "b-", lw=1.2)
    (dot,) = ax_map.plot([], [], "bo", ms=5)
    img = ax_fpv.imshow(depth[0], cmap="viridis_r", vmin=0, vmax=max_depth)
    ax_fpv.axis("off")
    writer = None
    try:
        for i in range(n):
            img.set_data(depth[i])
            pose, a = at("pose", i), at("action", i)
            z = f"{float(pose[2]):.2f} m" if pose is not None else "?"
            label = names[int(a)] if a is not None and 0 <= int(a) < len(names) else ("hover" if a == -1 else "?")
            ax_fpv.set_title(f"t={stamps[i] / 1e9:6.1f} s  z={z}\n{label}", fontsize=9)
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
