"""The ROS tests: a real roscore per test, the node through its launch file (driver off), a fake Bebop.

They need ROS 1 (Debian: ``apt-get install ros-core python3-rospy ...``, see .ci/run) and a Python
that imports both rospy and vertinav (a venv made with ``/usr/bin/python3 -m venv
--system-site-packages``). Without them they are skipped with the reason; under CI (``CI`` set) a
missing ROS is an error, so CI never skips them.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "ros" / "vertinav_bebop.launch"
FAKE = Path(__file__).with_name("fake_bebop.py")


def _missing() -> str | None:
    for tool in ("roscore", "roslaunch", "rosbag"):
        if shutil.which(tool) is None:
            return f"{tool} not found (ROS 1: apt-get install ros-core python3-rosbag, see .ci/run)"
    for mod in ("rospy", "rosbag", "sensor_msgs.msg"):
        try:
            if importlib.util.find_spec(mod.split(".")[0]) is None:
                raise ImportError(mod)
        except ImportError:
            return (f"python module {mod} is not importable from {sys.executable} (make the venv with "
                    f"/usr/bin/python3 -m venv --system-site-packages)")
    return None


MISSING = _missing()


def pytest_collection_modifyitems(config, items):
    for item in items:
        if Path(str(item.fspath)).parent == Path(__file__).parent:
            item.add_marker(pytest.mark.ros)
            if MISSING and not os.environ.get("CI"):
                item.add_marker(pytest.mark.skip(reason=f"ROS 1 is not installed: {MISSING}"))


@pytest.fixture(autouse=True)
def _ros_required_in_ci():
    if MISSING and os.environ.get("CI"):
        pytest.fail(f"CI must run the ROS tests, but {MISSING}")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Ros:
    """One roscore on a free loopback port, the launched node, and the fake Bebop."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.port = free_port()
        self.uri = f"http://127.0.0.1:{self.port}"
        self.env = {**os.environ, "ROS_MASTER_URI": self.uri, "ROS_IP": "127.0.0.1", "ROS_HOME": str(tmp / "ros_home"),
                    "ROS_LOG_DIR": str(tmp / "ros_log"), "ROS_PACKAGE_PATH": str(ROOT / "ros"),
                    "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"}
        self.env.pop("ROS_HOSTNAME", None)
        self.procs: list[tuple[str, subprocess.Popen]] = []
        self.core = self._spawn("roscore", ["roscore", "-p", str(self.port)])
        self.master = xmlrpc.client.ServerProxy(self.uri)
        deadline = time.monotonic() + 60
        while True:
            try:
                if self.master.getPid("/test")[0] == 1 and self.master.getParam("/test", "/run_id")[0] == 1:
                    break
            except OSError:
                pass
            if time.monotonic() > deadline or self.core.poll() is not None:
                raise RuntimeError(f"roscore did not start on {self.uri}: {self.log('roscore')}")
            time.sleep(0.1)

    def _spawn(self, name, cmd) -> subprocess.Popen:
        out = open(self.tmp / f"{name}.log", "w")
        p = subprocess.Popen(cmd, env=self.env, stdout=out, stderr=subprocess.STDOUT, process_group=0,
                             cwd=self.tmp)
        self.procs.append((name, p))
        return p

    def log(self, name) -> str:
        path = self.tmp / f"{name}.log"
        return path.read_text()[-4000:] if path.exists() else ""

    def set_param(self, name, value):
        code, msg, _ = self.master.setParam("/test", name, value)
        assert code == 1, msg

    def get_param(self, name):
        code, msg, value = self.master.getParam("/test", name)
        return value if code == 1 else None

    def launch(self, **args) -> subprocess.Popen:
        args = {"start_driver": "false", "python": sys.executable, "takeoff_settle": "1.0", **args}
        cmd = ["roslaunch", "--screen", str(LAUNCH), *(f"{k}:={v}" for k, v in args.items())]
        self.roslaunch = self._spawn("roslaunch", cmd)
        return self.roslaunch

    def fly(self, phases, timeout=180, **scenario) -> dict:
        """Run the fake Bebop through ``phases``; returns its record (see fake_bebop.py)."""
        sc = {"encoding": "32FC1", "size": [36, 48], "phases": phases, **scenario}
        if "sigint_pid" in sc and sc["sigint_pid"] is None:
            sc["sigint_pid"] = self.roslaunch.pid
        (self.tmp / "scenario.json").write_text(json.dumps(sc))
        out = self.tmp / "fake.json"
        fake = self._spawn("fake_bebop", [sys.executable, str(FAKE), str(self.tmp / "scenario.json"), str(out)])
        try:
            rc = fake.wait(timeout)
        except subprocess.TimeoutExpired:
            rc = None
        if rc != 0 or not out.exists():
            raise AssertionError(f"fake Bebop failed (rc {rc}):\n{self.log('fake_bebop')}\n--- roslaunch:\n"
                                 f"{self.log('roslaunch')}")
        return Flight(json.loads(out.read_text()), self)

    def close(self):
        for name, p in reversed(self.procs):
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGINT)
                    p.wait(15)
                except (subprocess.TimeoutExpired, ProcessLookupError):
                    try:
                        os.killpg(p.pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                    p.wait(5)


class Flight:
    """What the fake Bebop received, with helpers (times in s since the engage command)."""

    def __init__(self, record: dict, ros: Ros):
        self.phases, self.events, self.ros = record["phases"], record["events"], ros

    def times(self, kind, value=None):
        return [t for t, k, d in self.events if k == kind and (value is None or d == value)]

    def data(self, kind, t0=-1e9, t1=1e9):
        return [(t, d) for t, k, d in self.events if k == kind and t0 <= t < t1]

    def phase(self, i) -> dict:
        return self.phases[i]

    def first(self, kind, after, value=None, pred=None):
        for t, k, d in self.events:
            if k == kind and t >= after and (value is None or d == value) and (pred is None or pred(d)):
                return t
        return None

    def statuses(self, t0=-1e9, t1=1e9):
        return [d for t, d in self.data("status", t0, t1)]

    def context(self) -> str:
        return f"phases {self.phases}\n--- roslaunch log:\n{self.ros.log('roslaunch')}"


@pytest.fixture
def ros(tmp_path):
    r = Ros(tmp_path)
    try:
        yield r
    finally:
        r.close()


@pytest.fixture(scope="module")
def node_files(tmp_path_factory):
    """A tiny real checkpoint and a tiny ONNX depth model (input [1, 3, 32, 40])."""
    import torch
    import yaml

    from vertinav.modules import make_q_network
    from vertinav.policy import save_atomic

    d = tmp_path_factory.mktemp("node")
    torch.manual_seed(1)
    net_cfg = {"arch": "tsm", "shift": "forward", "channels": [8, 16, 16], "hidden": 32}
    net = make_q_network(net_cfg, num_actions=10, frames=6, height=36, width=48)
    with torch.no_grad():
        net.head.fc.weight.mul_(30.0)  # the greedy action then depends on the frames
    cfg = {"env": {"frames": 6, "image": {"mode": "scale", "min_depth": 0.1, "max_depth": 6.0, "size": None},
                   "sim": {}}, "network": net_cfg}
    ckpt = d / "checkpoint.pt"
    save_atomic({"format": "vertinav-d3qn-1", "config": yaml.safe_dump(cfg), "model": net.state_dict()}, ckpt)
    files = {"checkpoint": ckpt}
    try:
        import onnx
        from onnx import TensorProto, helper
    except ImportError:
        return files
    x = helper.make_tensor_value_info("rgb", TensorProto.FLOAT, [1, 3, 32, 40])
    y = helper.make_tensor_value_info("inverse_depth", TensorProto.FLOAT, [1, 32, 40])
    k = helper.make_tensor("k", TensorProto.FLOAT, [], [2.5])
    graph = helper.make_graph([helper.make_node("ReduceMean", ["rgb"], ["m"], axes=[1], keepdims=0),
                               helper.make_node("Abs", ["m"], ["a"]),
                               helper.make_node("Mul", ["a", "k"], ["inverse_depth"])], "tiny", [x], [y], [k])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, str(d / "tiny.onnx"))
    files["depth_model"] = d / "tiny.onnx"
    return files
