"""A real two-node Ray cluster on this machine: the sweep and the Ray collectors on both nodes, joined by address.

The cluster is what ``ray start`` makes on real machines (docs/scale-out.md, "On a Ray cluster"): a head
(``ray start --head --block``, 1 CPU, resource ``head``) and a second node (``ray start --address=HEAD
--block``, 1 CPU, resource ``node2``), each with a temp dir of its own under /tmp, ports of its own and the
cluster's authentication token. Nothing else on the machine can attach to it by accident: it is not in
/tmp/ray (where a plain ``ray.init()`` looks), and it is joined only by its address. The module fixture's
finalizer ends every process of it by pid (its ``ray start`` process groups, and whatever names its temp
dirs), on success or failure: ``ray stop`` would stop every Ray on the machine, other programs' too.

With 1 CPU per node, two tasks or actors of 1 CPU each run one on each node: the tests check that the work
ran on both (by Ray node id), not only that it ended.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import torch

from vertinav.distributed.cluster import ADDRESS, check_address, ray_init_args
from vertinav.training.collectors import collector_settings
from vertinav.training.config import compose_recipe

try:
    import ray
except ImportError:  # the tests of the address rule need no Ray
    ray = None

ROOT = Path(__file__).resolve().parents[1]
needs_ray = pytest.mark.skipif(ray is None, reason="Ray is not installed: pip install -e '.[ray]' (CI installs it)")
START_TIMEOUT_S = 180  # a node's `ray start` on a loaded 2-core machine takes 10-25 s
SMOKE_FRAMES = 320


def smoke_cfg(**collector):
    """The smoke recipe as a plain config, with collector keys set."""
    cfg = compose_recipe("smoke", resolve=True)
    collector.setdefault("prefetch", False)  # the default learner's local prefetch: only where a test asks for it
    cfg.collector.merge_with(collector)
    return cfg


# ----------------------------------------------------------------------------- the address rule (no cluster)
def test_without_an_address_vertinav_starts_a_ray_of_its_own_or_joins_ray_address(monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert ray_init_args(None, num_cpus=2) == {"address": "local", "num_cpus": 2}  # never a plain ray.init()
    assert ray_init_args("local", num_cpus=2) == {"address": "local", "num_cpus": 2}
    assert ray_init_args("10.0.0.5:6379", num_cpus=2) == {"address": "10.0.0.5:6379"}  # a cluster has its CPUs
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.5:6379")
    assert ray_init_args(None, num_cpus=2) == {"address": "10.0.0.5:6379"}
    assert ray_init_args("local") == {"address": "local"}


@pytest.mark.parametrize("value,ok", [("auto", True), ("local", True), ("10.0.0.5:6379", True),
                                      ("head-1.example.org:6379", True), ("ray://10.0.0.5:10001", True),
                                      ("[::1]:6379", True), ("10.0.0.5", False), ("10.0.0.5:0", False),
                                      ("10.0.0.5:70000", False), (6379, False), ("", False),
                                      ("http://10.0.0.5:6379", False)])
def test_an_address_is_local_auto_or_a_heads_host_and_port(value, ok):
    assert ADDRESS(value) is ok
    if not ok:
        with pytest.raises(ValueError, match=r"address=.*must be null .*HOST:PORT"):
            check_address(value)


def test_a_bad_collector_address_names_the_key():
    cfg = smoke_cfg(backend="ray", address="10.0.0.5")
    with pytest.raises(ValueError, match=r"collector.address='10.0.0.5': must be null or 'local', 'auto', HOST:PORT"):
        collector_settings(cfg.collector)
    assert collector_settings(smoke_cfg(backend="ray").collector)["address"] is None  # the default


# ------------------------------------------------------------------------------------------- the cluster
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("", 0))
        return s.getsockname()[1]


def _worker_ports() -> int:
    """The first of 100 ports, outside Ray's default worker range (10002-19999) and below Linux's ephemeral one."""
    for base in range(20000 + 100 * (os.getpid() % 50), 30000, 100):
        try:
            for port in (base, base + 99):
                with socket.socket() as s:
                    s.bind(("", port))
            return base
        except OSError:
            continue
    raise RuntimeError("no free block of 100 worker ports in 20000-29999")


def _node_args(temp_dir: Path, resource: str, first_worker_port: int) -> list[str]:
    return ["--block", f"--temp-dir={temp_dir}", "--num-cpus=1", "--num-gpus=0",
            f"--resources={json.dumps({resource: 1})}", "--object-store-memory=100000000", "--disable-usage-stats",
            f"--node-manager-port={_free_port()}", f"--object-manager-port={_free_port()}",
            f"--dashboard-agent-listen-port={_free_port()}", f"--dashboard-agent-grpc-port={_free_port()}",
            f"--metrics-export-port={_free_port()}", f"--runtime-env-agent-port={_free_port()}",
            f"--min-worker-port={first_worker_port}", f"--max-worker-port={first_worker_port + 49}"]


def _processes() -> dict[int, tuple[int, int, str]]:
    """pid -> (parent pid, process group, command line) of every process this user can read."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # after "pid (name) ": state, ppid, pgrp, ...
        out[int(entry)] = (int(fields[1]), int(fields[2]), cmd)
    return out


def _cluster_pids(groups: set[int], marks: list[str]) -> set[int]:
    """The processes of the cluster: in one of its ``ray start`` process groups, naming one of its temp dirs in
    their command line, or started by one of those (a worker renames itself ``ray::...``)."""
    procs = _processes()
    ours = {pid for pid, (_, pgrp, cmd) in procs.items() if pgrp in groups or any(m in cmd for m in marks)}
    while True:
        more = {pid for pid, (ppid, _, _) in procs.items() if ppid in ours} - ours
        if not more:
            break
        ours |= more
    ours.discard(os.getpid())
    return ours


def _stop_cluster(starts: list[subprocess.Popen], marks: list[str]):
    """SIGTERM to each ``ray start --block`` group (it stops its node's processes), SIGKILL to whatever is left."""
    groups = {p.pid for p in starts}
    for p in reversed(starts):  # the second node first, then the head
        try:
            os.killpg(p.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + 20
    for p in starts:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    for _ in range(3):
        left = _cluster_pids(groups, marks)
        if not left:
            return
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(2)
        for p in starts:
            p.poll()
    left = _cluster_pids(groups, marks)
    assert not left, f"cluster processes still running after SIGKILL: {sorted(left)}"


def _wait(what: str, ready, starts: list[subprocess.Popen], logs: list[Path]):
    deadline = time.monotonic() + START_TIMEOUT_S
    while not ready():
        for p, log in zip(starts, logs):
            assert p.poll() is None, f"{what}: `ray start` exited {p.returncode}:\n{log.read_text()[-3000:]}"
        assert time.monotonic() < deadline, f"{what}: not ready after {START_TIMEOUT_S} s"
        time.sleep(0.5)


@pytest.fixture(scope="module")
def cluster():
    """A head and a second node: ``{"address", "head", "node2" (node ids), "env" (for a driver), "base"}``."""
    if ray is None:
        pytest.skip("Ray is not installed: pip install -e '.[ray]' (CI installs it)")
    ray_cli = shutil.which("ray", path=str(Path(sys.executable).parent)) or shutil.which("ray")
    base = Path(tempfile.mkdtemp(prefix="vnray", dir="/tmp"))  # short: Ray's socket paths live under it
    head_dir, node2_dir = base / "ray", base / "node2"  # base/ray: where RAY_TMPDIR=base makes ray.init() look
    token = secrets.token_hex(32)  # `ray start` needs the cluster's token on every node and driver
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", "RAY_TMPDIR", "RAY_AUTH_TOKEN_PATH")}
    env.update(RAY_AUTH_TOKEN=token, RAY_USAGE_STATS_ENABLED="0")
    saved = {k: os.environ.get(k) for k in ("RAY_ADDRESS", "RAY_AUTH_TOKEN")}
    starts, logs = [], []
    workers = _worker_ports()
    try:
        head_dir.mkdir()
        node2_dir.mkdir()
        logs.append(base / "head.log")
        starts.append(subprocess.Popen(
            [ray_cli, "start", "--head", f"--port={_free_port()}", "--include-dashboard=false",
             *_node_args(head_dir, "head", workers)],
            env=env, stdout=logs[-1].open("w"), stderr=subprocess.STDOUT, start_new_session=True))
        address_file = head_dir / "ray_current_cluster"
        _wait("the head", address_file.exists, starts, logs)
        address = address_file.read_text().strip()
        logs.append(base / "node2.log")
        starts.append(subprocess.Popen(
            [ray_cli, "start", f"--address={address}", *_node_args(node2_dir, "node2", workers + 50)],
            env=env, stdout=logs[-1].open("w"), stderr=subprocess.STDOUT, start_new_session=True))
        os.environ.pop("RAY_ADDRESS", None)
        os.environ["RAY_AUTH_TOKEN"] = token
        ray.init(address=address, log_to_driver=False)
        try:
            _wait("the second node", lambda: sum(n["Alive"] for n in ray.nodes()) == 2, starts, logs)
            ids = {r: n["NodeID"] for n in ray.nodes() if n["Alive"] for r in ("head", "node2") if r in n["Resources"]}
        finally:
            ray.shutdown()  # each test joins the cluster the way the code under test does
        assert set(ids) == {"head", "node2"} and ids["head"] != ids["node2"], ids
        yield {"address": address, **ids, "env": env, "base": base}
    finally:
        if ray.is_initialized():
            ray.shutdown()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        _stop_cluster(starts, [str(base)])
        shutil.rmtree(base, ignore_errors=True)


def _node_of(actor) -> str:
    return ray.get(actor.__ray_call__.remote(lambda self: ray.get_runtime_context().get_node_id()))


@needs_ray
def test_ray_collectors_given_the_clusters_address_collect_on_both_nodes(cluster):
    from vertinav.training.builders import make_policy
    from vertinav.training.collectors import make_collector, train_env_fn

    cfg = smoke_cfg(backend="ray", num_collectors=2, init_random_frames=0, total_frames=32,
                    address=cluster["address"])
    make_env = train_env_fn(cfg.env)
    env = make_env()
    _, _, policy = make_policy(cfg, env)
    env.close()
    assert not ray.is_initialized()
    collector = make_collector(cfg, make_env, policy, seed=0)  # joins the cluster: collector.address
    try:
        assert ray.get_runtime_context().gcs_address == cluster["address"]
        # 1 CPU per node, 1 CPU per collector: one collector on each node
        assert {_node_of(a) for a in collector.remote_collectors} == {cluster["head"], cluster["node2"]}
        batches = [data for data in collector]  # (list() would ask RayCollector for a len it cannot give)
    finally:
        collector.shutdown()
        if ray.is_initialized():
            ray.shutdown()
    assert len(batches) == 2  # 32 frames, 16 a batch
    for data in batches:
        # 2 collectors x 2 drones = 4 rows, 16 / 4 = 4 steps each; one drone per row, as the recipe stores them
        assert data.batch_size == torch.Size([4, 4])
        assert data["pixels"].dtype == torch.uint8 and data["pixels"].shape[:2] == (4, 4)
        assert data["next", "reward"].shape == (4, 4, 1) and torch.isfinite(data["next", "reward"]).all()


@needs_ray
def test_a_sweep_given_the_clusters_address_trains_one_run_on_each_node(cluster, tmp_path):
    cmd = [sys.executable, str(ROOT / "recipes" / "sweep.py"), "recipe=smoke", "seeds=[0,1]",
           f"address={cluster['address']}", f"sweep_dir={tmp_path}", "resources.num_cpus=1", "evaluation.trials=1",
           "evaluation.maps=[map_a]", "evaluation.flight_time_cap=3.0"]
    t0 = time.monotonic()
    out = subprocess.run(cmd, cwd=ROOT, env=cluster["env"], capture_output=True, text=True, timeout=540)
    text = out.stdout + out.stderr
    assert out.returncode == 0, text[-4000:]
    assert out.stdout.strip().splitlines()[-1] == "seeds_done=2"
    assert "Connected to Ray cluster" in text and "Started a local Ray instance" not in text
    plan = json.loads((tmp_path / "sweep.json").read_text())["plan"]
    # both runs trained at once, one on each node (1 CPU each), and each wrote its whole-run checkpoint there
    assert {plan["nodes"][name]["id"] for name in ("smoke_s0", "smoke_s1")} == {cluster["head"], cluster["node2"]}
    from vertinav.distributed.sweep import checkpoint_frames

    for name in ("smoke_s0", "smoke_s1"):
        assert checkpoint_frames(tmp_path / name) == SMOKE_FRAMES
        node = plan["nodes"][name]["id"]
        assert f"[start] {name}: starts on {plan['nodes'][name]['ip']} (node {node[:12]})" in out.stdout
        assert f"[done] {name}: evaluated" in out.stdout
    assert len((tmp_path / "trials.csv").read_text().splitlines()) == 1 + 2
    print(f"two-node sweep: {time.monotonic() - t0:.0f} s")


HIJACK = r"""
import gc, json, sys, traceback
import ray
from vertinav.distributed.sweep import ray_imap_unordered
from vertinav.training.builders import make_policy
from vertinav.training.collectors import make_collector, train_env_fn
sys.path.insert(0, sys.argv[1])
from ray_cluster_cases import smoke_cfg

out = {"inits": []}  # every ray.init of this process: its arguments and where it was called from
_init = ray.init
def logged_init(*args, **kwargs):
    out["inits"].append({"kwargs": repr(kwargs), "from": "".join(traceback.format_stack(limit=6)[:-1])})
    return _init(*args, **kwargs)
ray.init = logged_init

ray.init(log_to_driver=False)  # the trap: a plain ray.init() joins the machine's `ray start` cluster
out["plain"] = ray.get_runtime_context().gcs_address
ray.shutdown()
cfg = smoke_cfg(backend="ray", num_collectors=1, init_random_frames=0, total_frames=16)  # collector.address null
make_env = train_env_fn(cfg.env)
collector = make_collector(cfg, make_env, make_policy(cfg, make_env())[2], seed=0)
out["collector"] = ray.get_runtime_context().gcs_address
out["collector_nodes"] = len(ray.nodes())
for data in collector:  # as the recipe: the last batch ends the collection (TorchRL then shuts its Ray down)
    out["collector_batch"] = list(data.batch_size)
collector.shutdown()
del collector, data
gc.collect()  # nothing of the collector calls Ray again once it is shut down
out["after_collector"] = ray.is_initialized()
def where(_):
    return ray.get_runtime_context().gcs_address
out["imap"] = list(ray_imap_unordered(where, [0]))[0]
ray.shutdown()
print("RESULT " + json.dumps(out))
"""


@needs_ray
def test_without_an_address_the_libraries_ray_never_joins_a_ray_start_cluster(cluster):
    """RAY_TMPDIR=base makes the cluster this process's 'machine-wide' `ray start` cluster (base/ray): a plain
    ``ray.init()`` joins it, the Ray collector and the evaluation's Ray tasks (no address) start Rays of their own."""
    env = {**cluster["env"], "RAY_TMPDIR": str(cluster["base"])}
    proc = subprocess.Popen([sys.executable, "-c", HIJACK, str(ROOT / "tests")], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        text, _ = proc.communicate(timeout=400)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    lines = [ln for ln in text.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, text[-4000:]
    out = json.loads(lines[-1][len("RESULT "):])
    assert out["plain"] == cluster["address"], text[-4000:]  # the trap is real here
    # the collector's Ray and the evaluation tasks' Ray: each a new local Ray (one node), never the cluster
    assert [i["kwargs"] for i in out["inits"]] == ["{'log_to_driver': False}", "{'address': 'local'}",
                                                   "{'address': 'local'}"], out["inits"]
    assert out["collector"] != cluster["address"] and out["collector_nodes"] == 1
    assert out["collector_batch"] == [2, 8]  # 1 collector x 2 drones, 16 frames
    assert out["after_collector"] is False
    assert out["imap"] not in (cluster["address"], out["collector"])
