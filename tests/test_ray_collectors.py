"""A real local Ray in this process (2 CPUs): make_collector's TorchRL Ray collector, evaluation jobs as Ray tasks."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import torch

from vertinav.training.builders import make_policy
from vertinav.training.collectors import collector_settings, make_collector, train_env_fn
from vertinav.training.config import compose_recipe
from script_loader import load_script

ROOT = Path(__file__).resolve().parents[1]
GREEDY_ACTION = 3


def smoke_cfg(**collector):
    """The smoke recipe as a plain config (every value resolved), with collector keys set."""
    cfg = compose_recipe("smoke", resolve=True)
    collector.setdefault("prefetch", False)  # the default learner's local prefetch: only where a test asks for it
    cfg.collector.merge_with(collector)
    return cfg


def build(cfg):
    make_env = train_env_fn(cfg.env)
    env = make_env()
    net, _, policy = make_policy(cfg, env)
    return make_env, env, net, policy


def greedy_to(net, policy, action: int):
    """Weights whose greedy action is ``action`` everywhere, and epsilon 0."""
    with torch.no_grad():
        policy[-1].eps.fill_(0.0)
        net.head.advantage.weight.zero_()
        net.head.advantage.bias.zero_()
        net.head.advantage.bias[action] = 5.0


def actions(data) -> torch.Tensor:
    return data["action"].float().argmax(-1).flatten()


def test_the_local_backend_is_the_recipes_collector():
    from torchrl.collectors import Collector

    cfg = smoke_cfg(total_frames=48, init_random_frames=0)
    make_env, env, _, policy = build(cfg)
    collector = make_collector(cfg, make_env, policy, env=env, frames_done=16)
    assert type(collector) is Collector and collector.env is env
    batches = list(collector)
    assert [b.batch_size for b in batches] == [torch.Size([2, 8])] * 2  # 48 - 16 frames left, 2 drones x 8 steps
    collector.shutdown()


@pytest.mark.parametrize("key,value,rule", [("backend", "rey", "must be one of local, ray"),
                                            ("num_collectors", 0, "integer >= 1"),
                                            ("weight_update_interval", 1.5, "integer >= 1"),
                                            ("frames_per_batch", 12, "multiple of collector.num_collectors=8")])
def test_bad_collector_settings_name_the_key(key, value, rule):
    cfg = smoke_cfg(backend="ray", num_collectors=8 if key == "frames_per_batch" else 2)
    cfg.collector[key] = value
    with pytest.raises(ValueError, match=f"collector.{key}=.*{rule}"):
        collector_settings(cfg.collector)


try:
    import ray
except ImportError:  # the tests above need no Ray
    ray = None


@pytest.fixture(scope="module")
def local_ray():
    if ray is None:
        pytest.skip("Ray is not installed: pip install -e '.[ray]' (CI installs it)")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_async_collection_with_n_step_returns_is_refused(local_ray):
    cfg = smoke_cfg(backend="ray", sync=False)
    make_env, _, _, policy = build(cfg)
    with pytest.raises(ValueError, match=r"collector.sync=false .*loss.n_steps=3"):
        make_collector(cfg, make_env, policy)


def test_two_ray_collectors_give_full_batches_and_take_the_pushed_weights(local_ray):
    """Every batch holds frames_per_batch frames, one drone per row; every 2nd push call reaches the collectors."""
    cfg = smoke_cfg(backend="ray", num_collectors=2, weight_update_interval=2, init_random_frames=0, total_frames=96)
    make_env, env, net, policy = build(cfg)
    local_collector = make_collector(smoke_cfg(total_frames=16, init_random_frames=0), make_env, policy, env=env)
    local = next(iter(local_collector))
    local_collector.shutdown()
    collector = make_collector(cfg, make_env, policy, seed=0)
    assert type(collector).__name__ == "RayCollector" and collector.num_collectors == 2
    seen = []
    for i, data in enumerate(collector):
        # 2 collectors x 2 drones = 4 rows, 16 / 4 = 4 steps each; the local batch is 2 drones x 8 steps
        assert data.batch_size == torch.Size([4, 4])
        assert set(data.keys(True, True)) == set(local.keys(True, True))
        assert data["pixels"].shape[-3:] == local["pixels"].shape[-3:] and data["pixels"].dtype == torch.uint8
        seen.append(actions(data))
        if i == 2:  # the learner changes its weights after batch 2
            greedy_to(net, policy, GREEDY_ACTION)
        collector.update_policy_weights_()  # as the recipe, once a batch: calls 2, 4, 6 push (interval 2)
    collector.shutdown()
    assert len(seen) == 6  # 96 frames
    assert not (seen[3] == GREEDY_ACTION).all(), "call 3 (after batch 2) pushed, though the interval is 2"
    for batch in seen[4:]:
        assert (batch == GREEDY_ACTION).all(), "the remote collectors did not take the weights of call 4"


def _collect(cfg, change_after=None):
    """The actions of every batch of a seeded Ray collection; the learner turns greedy after batch
    ``change_after`` and calls update_policy_weights_() after every batch, as the recipe does."""
    torch.manual_seed(0)  # the same initial weights
    make_env, _, net, policy = build(cfg)
    collector = make_collector(cfg, make_env, policy, seed=7)
    seen = []
    for i, data in enumerate(collector):
        seen.append(actions(data))
        if i == change_after:
            greedy_to(net, policy, GREEDY_ACTION)
        collector.update_policy_weights_()
    collector.shutdown()
    return type(collector).__name__, seen


def test_a_prefetching_collector_collects_each_batch_with_the_weights_of_one_batch_earlier(local_ray):
    """Batch k+1 is asked for before the learner learns from batch k: with unchanged weights the batches
    are those of the plain Ray collector; a push after batch 2 reaches batch 4, not batch 3."""
    cfg = dict(backend="ray", num_collectors=1, init_random_frames=0, total_frames=96)
    plain_name, plain = _collect(smoke_cfg(**cfg))
    name, same = _collect(smoke_cfg(**cfg, prefetch=True))
    assert (plain_name, name) == ("RayCollector", "PrefetchingRayCollector")
    assert len(same) == len(plain) == 6 and all(torch.equal(a, b) for a, b in zip(same, plain))
    _, lagged = _collect(smoke_cfg(**cfg, prefetch=True), change_after=2)
    assert all(torch.equal(a, b) for a, b in zip(lagged[:4], plain[:4]))  # batch 3 was on its way already
    assert not (lagged[3] == GREEDY_ACTION).all()
    for batch in lagged[4:]:
        assert (batch == GREEDY_ACTION).all()
    _, again = _collect(smoke_cfg(**cfg, prefetch=True), change_after=2)
    assert all(torch.equal(a, b) for a, b in zip(again, lagged))  # a function of the seed


@pytest.mark.parametrize("collector, rule", [({"prefetch": "yes"}, "must be true or false"),
                                             ({"backend": "ray", "sync": False, "prefetch": True},
                                              "needs collector.sync=true"),
                                             ({"backend": "ray", "prefetch": 1}, "must be true or false")])
def test_prefetch_needs_synchronous_ray_collectors(collector, rule):
    cfg = smoke_cfg(**collector)
    with pytest.raises(ValueError, match=rule):
        collector_settings(cfg.collector)


def test_remote_collectors_send_back_only_the_keys_asked_for(local_ray):
    """make_collector(keys=...): a remote batch holds those entries (a nested key with its sub-tree), equal to the
    whole batch's; the recipe asks for what its loop reads."""
    cfg = smoke_cfg(backend="ray", num_collectors=1, init_random_frames=0, total_frames=32, prefetch=True)
    recipe = load_script("recipes/d3qn.py")
    batches = {}
    for name, keys in (("all", None), ("read", recipe.READ_KEYS)):
        torch.manual_seed(0)
        make_env, _, _, policy = build(cfg)
        collector = make_collector(cfg, make_env, policy, seed=7, keys=keys)
        batches[name] = [data for data in collector]  # (no len(): RayCollector has none)
        collector.shutdown()
    whole, read = batches["all"], batches["read"]
    assert ("next", "depth") in whole[0].keys(True, True) and ("next", "lidar") in whole[0].keys(True, True)
    terms = {k for k in whole[0].keys(True, True) if isinstance(k, tuple) and k[:2] == ("next", "reward_terms")}
    want = {*(k if isinstance(k, str) else tuple(k) for k in recipe.STORED_KEYS), ("next", "episode_reward"),
            ("next", "travel_distance"), *terms}
    assert len(terms) >= 5 and set(read[0].keys(True, True)) == want
    for a, b in zip(whole, read):
        bad = [key for key in sorted(want, key=str) if not torch.equal(a[key], b[key])]
        assert not bad, bad


def test_every_remote_drone_and_episode_starts_from_a_pose_of_its_own(local_ray):
    """Seeded remote envs: no two drones of two collectors share a seed, and a drone's next episode does not
    repeat its first start pose (its generator is not restarted after the first reset)."""
    cfg = smoke_cfg(backend="ray", num_collectors=2, init_random_frames=0, total_frames=64, frames_per_batch=64)
    cfg.env.sim.max_steps = 4  # episodes of 4 steps: each drone starts 4 times in its 16 steps
    make_env, _, _, policy = build(cfg)
    collector = make_collector(cfg, make_env, policy, seed=7)
    data = next(iter(collector))
    collector.shutdown()
    assert data.batch_size == torch.Size([4, 16])  # 2 collectors x 2 drones
    done = data["next", "done"].squeeze(-1)
    starts = [data["pose"][row, t] for row in range(4) for t in range(16) if t == 0 or done[row, t - 1]]
    assert len(starts) == 4 * 4
    for i in range(len(starts)):
        for j in range(i):
            assert not torch.allclose(starts[i], starts[j]), (i, j)


def test_ray_collection_is_a_function_of_the_seed(local_ray):
    cfg = smoke_cfg(backend="ray", num_collectors=2, init_random_frames=0, total_frames=32)
    runs = []
    for _ in range(2):
        torch.manual_seed(0)  # the same initial weights
        make_env, _, _, policy = build(cfg)
        collector = make_collector(cfg, make_env, policy, seed=7)
        runs.append([d for d in collector])
        collector.shutdown()
    assert len(runs[0]) == len(runs[1]) == 2
    for a, b in zip(*runs):  # every entry: the actions, and the drones' poses, depth and rewards they lead to
        assert set(a.keys(True, True)) == set(b.keys(True, True))
        bad = [k for k in a.keys(True, True) if not torch.equal(a[k], b[k])]
        assert not bad, bad


def _evaluate_module():
    return load_script("recipes/evaluate.py")


def test_a_ray_evaluated_job_equals_the_local_one_trial_for_trial(local_ray, tmp_path):
    evaluate = _evaluate_module()
    common = ["trials=2", "maps=[map_a]", "generalisation=null", "flight_time_cap=4.0", "record.trials=0",
              "jobs=1", "threads=1", "~methods",
              f"+methods={{random: null, proposed: {ROOT / 'checkpoints' / 'd3qn_proposed.pt'}}}"]
    rows = {}
    for backend in ("local", "ray"):
        evaluate.main([*common, f"backend={backend}", f"out_dir={tmp_path / backend}"])
        with open(tmp_path / backend / "trials.csv", newline="") as f:
            rows[backend] = sorted(csv.DictReader(f), key=lambda r: (r["method"], int(r["trial"])))
    assert len(rows["local"]) == 4 and {r["method"] for r in rows["local"]} == {"random", "proposed"}
    assert rows["ray"] == rows["local"]
    assert any(float(r["travel_distance"]) > 0 for r in rows["local"])  # something flew


def test_an_unknown_evaluation_backend_is_refused(tmp_path):
    evaluate = _evaluate_module()
    with pytest.raises(SystemExit, match="backend must be 'local' or 'ray'"):
        evaluate.main(["trials=1", "maps=[map_a]", "generalisation=null", "flight_time_cap=1.0",
                       "record.trials=0", "backend=slurm", f"out_dir={tmp_path}"])
