"""The training bar: ETA over a sliding window, updates/s, the latest evaluation, nothing printed onto it."""

from __future__ import annotations

import io
import logging

import pytest

import vertinav.training.progress as progress_module
from vertinav.training.progress import Progress


class Clock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


@pytest.fixture
def clock(monkeypatch):
    c = Clock()
    monkeypatch.setattr(progress_module.time, "monotonic", c)
    return c


def test_the_eta_follows_the_recent_rate_not_the_fast_random_start(clock):
    out = io.StringIO()
    bar = Progress(total=150_000, frames=0, updates=0, learn_from=2000, window_s=180.0, file=out)
    for f in range(16, 2000, 16):  # random frames: 400 frames/s
        clock.t += 16 / 400
        bar.update(f, 0)
    assert "ETA ?" in bar.bar.postfix and "learning from 2000 frames" in bar.bar.postfix
    frames, updates = 2000, 0
    for _ in range(2000):  # learning: 50 frames/s, 25 updates/s, for 640 s
        clock.t += 16 / 50
        frames, updates = frames + 16, updates + 8
        bar.update(frames, updates)
    fps, ups, left = bar.rates()
    assert fps == pytest.approx(50.0) and ups == pytest.approx(25.0)
    assert left == pytest.approx((150_000 - frames) / 50.0)
    whole_run = (150_000 - frames) / (frames / (clock.t - 1000.0))  # what a mean from the start would say
    assert progress_module._clock(left) == "38:40" != progress_module._clock(whole_run)
    assert "ETA 38:40" in bar.bar.postfix and "25.0 updates/s" in bar.bar.postfix
    bar.set(eval="map_a 44.1 m @ 20000")
    bar.update(frames + 16, updates + 8)
    assert bar.bar.postfix.endswith("eval map_a 44.1 m @ 20000")
    bar.close()
    assert out.getvalue().count("\n") <= 1  # one bar, redrawn in place


def test_a_resumed_run_starts_its_bar_and_rates_at_the_checkpoint(clock):
    bar = Progress(total=1000, frames=600, updates=300, learn_from=0, file=io.StringIO())
    assert bar.bar.n == 600
    clock.t += 10
    bar.update(700, 350)
    assert bar.rates()[:2] == (pytest.approx(10.0), pytest.approx(5.0))
    bar.close()


def test_library_info_lines_do_not_print_onto_the_bar(capsys):
    logger = logging.getLogger("torchrl")
    level = logger.level
    try:
        logger.setLevel(logging.INFO)
        bar = Progress(total=10, frames=0, updates=0, learn_from=0, file=io.StringIO())
        logger.info("Initialized LazyTensorStorage with torch.Size([1000]) shape")
        bar.close()
        assert "Initialized" not in capsys.readouterr().err
    finally:
        logger.setLevel(level)
