"""One progress bar for a training run: frames, an ETA over a sliding window, updates/s, the latest evaluation.

The ETA and the rates come from the last ``window_s`` seconds (default 3 minutes), not from the
start of the run: random frames before learning starts run many times faster than learning ones,
and a resumed run has no history, so averages over the whole run swing. Other lines go through
:meth:`Progress.write`, above the bar; TorchRL's INFO logging is lowered to WARNING (:func:`quiet_library_logs`)
so that nothing prints onto the bar.
"""

from __future__ import annotations

import collections
import logging
import math
import sys
import time

import tqdm


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:d}:{s:02d}"


def quiet_library_logs():
    """TorchRL's INFO lines (storage initialised, ...) would print onto the bar: WARNING and up only."""
    logging.getLogger("torchrl").setLevel(logging.WARNING)


class Progress:
    def __init__(self, total: int, frames: int, updates: int, learn_from: int, window_s: float = 180.0,
                 file=None, disable: bool = False):
        quiet_library_logs()
        self.total, self.learn_from, self.window_s = int(total), int(learn_from), float(window_s)
        self.samples = collections.deque([(time.monotonic(), int(frames), int(updates))])
        self.stats: dict[str, str] = {}
        self.bar = tqdm.tqdm(total=self.total, initial=int(frames), unit="frame", dynamic_ncols=True,
                             file=file or sys.stderr, disable=disable, smoothing=0,
                             bar_format="{percentage:3.0f}%|{bar:20}| {n_fmt}/{total_fmt} frames "
                                        "[{elapsed} elapsed{postfix}]")

    def rates(self) -> tuple[float, float, float]:
        """(frames/s, updates/s, seconds left) over the sliding window."""
        (t0, f0, u0), (t1, f1, u1) = self.samples[0], self.samples[-1]
        dt = t1 - t0
        if dt <= 0:
            return math.nan, math.nan, math.nan
        fps, ups = (f1 - f0) / dt, (u1 - u0) / dt
        left = (self.total - f1) / fps if fps > 0 else math.nan
        if f1 < self.learn_from:  # random frames are fast: the window's rate says nothing yet
            left = math.nan
        return fps, ups, left

    def update(self, frames: int, updates: int):
        now = time.monotonic()
        self.samples.append((now, int(frames), int(updates)))
        while len(self.samples) > 2 and now - self.samples[1][0] >= self.window_s:
            self.samples.popleft()
        fps, ups, left = self.rates()
        self.bar.update(int(frames) - self.bar.n)
        parts = [f"ETA {_clock(left)}", f"{fps:.0f} frames/s" if math.isfinite(fps) else "",
                 f"{ups:.1f} updates/s" if frames >= self.learn_from else f"learning from {self.learn_from} frames"]
        parts += [f"{k} {v}" for k, v in self.stats.items()]
        self.bar.set_postfix_str(", ".join(p for p in parts if p), refresh=False)
        self.bar.refresh()

    def set(self, **stats):
        """Shown after the rates: e.g. ``ret="-12.3"``, ``eval="map_a 44.1 m @ 20000"``."""
        self.stats.update({k: str(v) for k, v in stats.items()})

    def show(self, metrics: dict):
        """The exploration rate and, when episodes ended since the last log line, their return and distance."""
        self.set(eps=f"{metrics['eps']:.2f}")
        if "episode_return" in metrics:
            self.set(ret=f"{metrics['episode_return']:.1f}", td=f"{metrics['episode_travel_distance']:.1f} m")

    def write(self, text: str):
        self.bar.write(text, file=sys.stdout)

    def close(self):
        self.bar.close()
