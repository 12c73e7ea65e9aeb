"""collector.backend=local with collector.prefetch=true: TorchRL's Collector in a process of its own, one batch
ahead of the learner (vertinav.training.local_prefetch), with no Ray: the fixed weight lag, a function of the seed,
the Ray prefetching collector's batches, and the recipe's run the same twice."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from test_ray_collectors import GREEDY_ACTION, actions, build, greedy_to, smoke_cfg
from vertinav.training.collectors import in_other_process, make_collector

ROOT = Path(__file__).resolve().parents[1]
CFG = dict(num_collectors=1, init_random_frames=0, total_frames=96, prefetch=True)


def _collect(cfg, change_after=None, seed=7):
    """The batches of a seeded collection; the learner turns greedy after batch ``change_after`` and calls
    update_policy_weights_() after every batch, as the recipe does."""
    torch.manual_seed(0)  # the same initial weights
    make_env, _, net, policy = build(cfg)
    collector = make_collector(cfg, make_env, policy, seed=seed)
    seen = []
    for i, data in enumerate(collector):
        seen.append(data)
        if i == change_after:
            greedy_to(net, policy, GREEDY_ACTION)
        collector.update_policy_weights_()
    collector.shutdown()
    return type(collector).__name__, seen


def _same(a, b) -> bool:
    return len(a) == len(b) and all((x == y).all() for x, y in zip(a, b))


def test_a_push_after_batch_k_reaches_batch_k_plus_2_and_the_batches_follow_the_seed():
    name, lagged = _collect(smoke_cfg(backend="local", **CFG), change_after=2)
    assert name == "LocalPrefetchCollector" and len(lagged) == 6  # 96 frames, 16 a batch
    assert [b.batch_size for b in lagged] == [torch.Size([2, 8])] * 6  # one drone a row, as the local collector's
    assert not (actions(lagged[3]) == GREEDY_ACTION).all()  # batch 3 was on its way already
    for batch in lagged[4:]:
        assert (actions(batch) == GREEDY_ACTION).all()
    _, again = _collect(smoke_cfg(backend="local", **CFG), change_after=2)
    assert _same(again, lagged)  # a function of the seed
    _, other = _collect(smoke_cfg(backend="local", **CFG), change_after=2, seed=8)
    assert not (other[0]["pixels"] == lagged[0]["pixels"]).all()


def test_the_local_prefetching_collector_gives_the_ray_one_s_batches():
    """The same seed: the same batches as collector.backend=ray with one collector a batch ahead."""
    ray = pytest.importorskip("ray", reason="the comparison needs Ray: pip install -e '.[ray]' (CI installs it)")
    _, local = _collect(smoke_cfg(backend="local", **CFG), change_after=2)
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        name, remote = _collect(smoke_cfg(backend="ray", **CFG), change_after=2)
    finally:
        ray.shutdown()
    assert name == "PrefetchingRayCollector"
    assert set(local[0].keys(True, True)) == set(remote[0].keys(True, True))
    assert _same(local, remote)


def test_a_failing_collector_process_is_an_error_with_its_traceback():
    cfg = smoke_cfg(backend="local", **CFG)
    _, _, _, policy = build(cfg)
    collector = make_collector(cfg, _no_env, policy, seed=0)
    with pytest.raises(RuntimeError, match="(?s)collector process failed.*no env here"):
        next(iter(collector))
    collector.shutdown()


def _no_env():
    raise OSError("no env here")


def test_prefetching_collectors_step_in_another_process():
    assert in_other_process(smoke_cfg(backend="local", prefetch=True).collector)
    assert in_other_process(smoke_cfg(backend="ray").collector)
    assert not in_other_process(smoke_cfg(backend="local").collector)


def _train(run_dir, *extra):
    out = subprocess.run([sys.executable, str(ROOT / "recipes" / "d3qn.py"), "--config-name", "smoke",
                          f"run_dir={run_dir}", "collector.prefetch=true", *extra, "collector.total_frames=128",
                          "collector.init_random_frames=32", "logger.eval_interval=0", "checkpoint.interval=64",
                          "threads=1"], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    from vertinav.policy import load_checkpoint

    return load_checkpoint(Path(run_dir) / "checkpoint.pt")


def test_the_recipe_with_local_prefetch_gives_the_same_weights_for_the_same_seed_as_one_ray_collector(tmp_path):
    """The same seed twice: the same weights; and (with Ray installed, as in CI) the weights of
    collector.backend=ray collector.num_collectors=1 collector.prefetch=true, bit for bit: the fast recipe's
    collection without Ray."""
    a, b = _train(tmp_path / "a"), _train(tmp_path / "b")
    assert a["counters"]["frames"] == 128 and a["counters"]["updates"] == 7  # batches ending at 32, 48, .., 128
    assert a["env"] is None and a["collector"] is None  # the drones live in the collector process
    runs = {"again": b}
    try:
        import ray  # noqa: F401
    except ImportError:
        pass
    else:
        runs["ray"] = _train(tmp_path / "ray", "collector.backend=ray", "collector.num_collectors=1")
    for name, other in runs.items():
        assert other["counters"] == a["counters"], name
        assert other["model"].keys() == a["model"].keys(), name
        for k in a["model"]:
            assert torch.equal(a["model"][k], other["model"][k]), (name, k)


def test_a_run_that_stops_with_a_batch_in_flight_ends_its_collector_process():
    """The recipe breaks out of its loop on Ctrl-C while the next batch is being collected: shutdown takes that
    batch off the pipe, and the child ends on its close request, not at the terminate fallback."""
    import time

    cfg = smoke_cfg(backend="local", **CFG)
    make_env, _, _, policy = build(cfg)
    collector = make_collector(cfg, make_env, policy, seed=0)
    for _ in collector:
        break  # batch 1 is in flight
    t0 = time.perf_counter()
    collector.shutdown()
    assert not collector._proc.is_alive() and collector._proc.exitcode == 0
    assert time.perf_counter() - t0 < 25.0
