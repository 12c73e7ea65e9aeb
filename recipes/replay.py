"""Replay a flight recording through a policy, offline: what would it have commanded?

    python recipes/replay.py recording=FLIGHT.mcap checkpoint=runs/d3qn_proposed/checkpoint.pt [out=DIR]
    python recipes/replay.py recording=F.mcap checkpoint=P.pt frame_timeout=1.0 watchdog_hz=0 plot=false
    python recipes/replay.py --help            # every key, its type and rule

``@hydra.main`` over ``recipes/config/replay.yaml``, typed by ``ReplayConfig`` (``vertinav/eval/config.py``):
a mistyped key gets "did you mean", a value of the wrong type or out of its range names the key and its
rule, in one line, before the recording is read.

The depth frames of the recording (``/vertinav/depth`` and the refused ones on
``/vertinav/depth_rejected``, in time order; or ``/bebop/image_raw`` through
``depth_model`` when the recording has RGB only) go through a
:class:`~vertinav.deploy.runner.PolicyRunner` at their recorded stamps, so the
runner's timing rules act as in flight: frames closer than the training control
period are skipped (``PolicyRunner.due``; ``every_frame=true`` feeds them all), a gap longer than
``frame_timeout`` restarts the frame history, and the watchdog (``PolicyRunner.tick``, simulated at
``watchdog_hz`` between frames) hovers and counts faults while frames are
missing. Any recording in vertinav's one format reads (a real flight, a simulated
one, an evaluation trial); a torn file (the node was killed) is read up to its
last complete chunk, every chunk CRC-checked.

Writes ``DIR/commands.csv`` (one row per decision or watchdog command, with the
recorded command at the same time when there is one) and ``DIR/commands.png``
(v_x, omega, v_z commanded over time, replayed vs recorded). DIR defaults to
``<recording stem>_replay`` next to the recording. Prints a summary, then as the
last line ``replay_commands=<n> agreement=<fraction or nan>``.

The policy flies as its file's config says: its control rate thins the frames, its frame stack,
image pipeline and depth range make the network's input, its actions are the commands. Frames
are taken at the recording's size (resized as in training when the network's differs). A
recording that names the env it was flown in (an evaluation trial: ``action_names``,
``camera``) must name the policy's: another action list or camera is refused, naming the key
(``env.sim.actions``, ``env.sim.camera``). The recording's settings (``frame_timeout``,
``envelope``, ``twist_scale``) are checked as it is read; a bad one, a bad setting, a missing
file or Ctrl-C ends with one line (``vertinav.cli.one_line_errors``).
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import hydra
import numpy as np

from vertinav.deploy.envelope import DEFAULT_MAX_ANGULAR, DEFAULT_MAX_LINEAR, DEFAULT_MAX_VERTICAL, from_twist
from vertinav.deploy.recording import RecordingError, read_flight
from vertinav.deploy.runner import PolicyRunner
from vertinav.eval.config import call_hydra, check_command_line, keep_outcome, validate  # registers the schema

COLUMNS = ["stamp", "source", "status", "reason", "action_index", "action_name", "vx", "wz", "vz",
           "linear_x", "linear_y", "linear_z", "angular_z", "q_max", "rec_action", "rec_vx", "rec_wz", "rec_vz"]


def _depth_frames(flight, cfg: dict, runner):
    """The frames the runner saw in flight, flown and refused, in time order: (list of arrays, stamps)."""
    if len(flight["depth"]) or len(flight["rejected"]):
        frames = [(float(t), d) for t, d in zip(flight["depth_stamps"], flight["depth"])]
        frames += [(float(t), d) for t, d in zip(flight["rejected_stamps"], flight["rejected"])]
        frames.sort(key=lambda f: f[0])
        return [d for _, d in frames], np.asarray([t for t, _ in frames], dtype=np.float64)
    if len(flight["rgb"]) and cfg["depth_model"] is not None:
        from vertinav.deploy.depth_estimation import OnnxDepthEstimator, RGBToDepth

        est = RGBToDepth(OnnxDepthEstimator(Path(cfg["depth_model"]), scale=cfg["depth_scale"],
                                            shift=cfg["depth_shift"]),
                         out_size=runner.input_shape)
        return [est.estimate(img) for img in flight["rgb"]], flight["rgb_stamps"]
    raise SystemExit(f"{flight['path']}: no depth frames (/vertinav/depth)"
                     + (" -- it has RGB frames: give depth_model=MODEL.onnx" if len(flight["rgb"]) else ""))


def _recorded_lookup(flight, scale):
    """stamp_ns -> (action, vx, wz, vz) of the recorded command at exactly that time.

    The physical command (``/vertinav/command``) when the recording has it, else ``cmd_vel``
    converted back with the recording's Twist scale. The node's watchdog stamps its hover (or land)
    with the clock's time, and under a simulated clock that can be a frame's own stamp (an inference
    that overran ``inference_timeout`` while the clock stood still). When one stamp holds several
    commands, the frame's decision is the one returned: the command with an action index >= 0, which
    the watchdog never sends; else the last one.
    """
    nan = (math.nan, math.nan, math.nan)
    velocities: dict[int, list] = {}
    if len(flight["command"]):
        for ns, (vx, wz, vz) in zip(flight["command_stamps_ns"], flight["command"]):
            velocities.setdefault(int(ns), []).append((float(vx), float(wz), float(vz)))
    else:
        for ns, tw in zip(flight["twist_stamps_ns"], flight["twist"]):
            v = from_twist(tuple(tw), **scale)
            velocities.setdefault(int(ns), []).append((v.vx, v.wz, v.vz))
    actions: dict[int, list] = {}
    for ns, a in zip(flight["action_stamps_ns"], flight["action"]):
        actions.setdefault(int(ns), []).append(int(a))
    rec = {}
    for ns in velocities.keys() | actions.keys():
        acts, vels = actions.get(ns, []), velocities.get(ns, [])
        entries = [[acts[i] if i < len(acts) else None, *(vels[i] if i < len(vels) else nan)]
                   for i in range(max(len(acts), len(vels)))]  # the k-th action goes with the k-th command
        decided = [e for e in entries if e[0] is not None and e[0] >= 0]
        rec[ns] = decided[-1] if decided else entries[-1]
    return rec


def replay(flight: dict, runner: PolicyRunner, watchdog_hz: float = 10.0, every_frame: bool = False,
           depth=None, stamps=None, scale: dict | None = None) -> list[dict]:
    """Run ``runner`` over the recording's frames; one row (a dict of :data:`COLUMNS`) per command."""
    if depth is None:
        depth, stamps = flight["depth"], flight["depth_stamps"]
    stamps_ns = np.round(np.asarray(stamps) * 1e9).astype(np.int64)
    recorded = _recorded_lookup(flight, scale or {})
    period = 1.0 / watchdog_hz if watchdog_hz > 0 else math.inf
    rows = []

    def row(cmd, source, ns=None):
        rec = recorded.get(ns, [None, math.nan, math.nan, math.nan]) if ns is not None else \
            [None, math.nan, math.nan, math.nan]
        q = cmd.q_values
        rows.append({"stamp": cmd.stamp, "source": source, "status": cmd.status, "reason": cmd.reason,
                     "action_index": cmd.action_index, "action_name": cmd.action_name, "vx": cmd.vx,
                     "wz": cmd.wz, "vz": cmd.vz, "linear_x": cmd.twist.linear_x, "linear_y": cmd.twist.linear_y,
                     "linear_z": cmd.twist.linear_z, "angular_z": cmd.twist.angular_z,
                     "q_max": float(np.max(q)) if q is not None else math.nan,
                     "rec_action": "" if rec[0] is None else rec[0], "rec_vx": rec[1], "rec_wz": rec[2],
                     "rec_vz": rec[3]})

    last = None
    for frame, stamp, ns in zip(depth, stamps, stamps_ns):
        stamp = float(stamp)
        if last is not None and math.isfinite(period):  # the watchdog between two frames
            t = last + period
            while t < stamp:
                cmd = runner.tick(t)
                if cmd is not None:
                    row(cmd, "watchdog")
                t += period
        if not every_frame and not runner.due(stamp):
            continue
        row(runner.step(frame, stamp), "frame", int(ns))
        last = stamp
    return rows


def write_csv(rows, path: Path):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def plot(rows, path: Path, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([r["stamp"] for r in rows])
    fig, axes = plt.subplots(3, 1, figsize=(9, 6.5), sharex=True)
    for ax, key, label in zip(axes, ("vx", "wz", "vz"), ("v_x (m/s)", "omega (rad/s)", "v_z (m/s)")):
        ax.step(t, [r[key] for r in rows], where="post", label="replayed", lw=1.6)
        rec = np.array([r["rec_" + key] for r in rows], dtype=float)
        if np.isfinite(rec).any():
            ax.step(t, rec, where="post", label="recorded", lw=1.0, ls="--")
        hov = [r["stamp"] for r in rows if r["status"] != "ok"]
        if hov:
            ax.plot(hov, np.zeros(len(hov)), "rx", ms=4, label="hover/land")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def check_recording_env(flight: dict, info: dict, checkpoint) -> None:
    """Refuse a recording flown in another env than the policy's: the action list it names
    (``action_names``) and its depth camera (``camera``) must be the policy file's, else
    :class:`RecordingError` names the policy config key. A recording that names neither (a real flight)
    passes."""
    meta, path = flight["metadata"], flight["path"]
    names = [str(a.get("name", f"action{i}")) for i, a in enumerate(info["actions"])]
    if "action_names" in meta and list(meta["action_names"]) != names:
        raise RecordingError(f"{path} was flown with the actions {meta['action_names']}, but {checkpoint} was "
                             f"trained with env.sim.actions {names}: its recorded action indices are not this "
                             "policy's; replay it with a policy of the same action list")
    if "camera" in meta:
        cam, want = dict(meta["camera"]), dict(info["camera"])
        differ = sorted(k for k in set(cam) | set(want)
                        if float(cam.get(k, math.nan)) != float(want.get(k, math.nan)))
        if differ:
            raise RecordingError(f"{path} was flown with the depth camera {cam}, but {checkpoint} was trained with "
                                 f"env.sim.camera {want} (they differ in {', '.join(differ)}); replay it with a "
                                 "policy of the same camera")


def replay_recording(cfg: dict) -> dict:
    """Replay ``cfg["recording"]`` through ``cfg["checkpoint"]`` (checked settings of ``ReplayConfig``); writes
    commands.csv (and commands.png) and returns the rows, the paths, the agreement and the runner."""
    recording, checkpoint = Path(cfg["recording"]), Path(cfg["checkpoint"])
    flight = read_flight(recording, allow_truncated=True)  # its metadata checked (RecordingError)
    if flight["truncated"]:
        print(f"{recording}: truncated (no MCAP footer); replaying its complete chunks")
    meta = flight["metadata"]
    frame_timeout = cfg["frame_timeout"] if cfg["frame_timeout"] is not None else float(meta.get("frame_timeout",
                                                                                                  0.5))
    scale = {"max_linear": DEFAULT_MAX_LINEAR, "max_angular": DEFAULT_MAX_ANGULAR,
             "max_vertical": DEFAULT_MAX_VERTICAL, **(meta.get("twist_scale") or {})}
    from vertinav.policy import load_q_network

    net, info = load_q_network(checkpoint)
    check_recording_env(flight, info, checkpoint)
    # the frames at the recording's size (an evaluation's are the camera's, a flight's the runner's)
    shape = tuple(flight["depth"].shape[1:]) if len(flight["depth"]) else None
    # offline the processing time is not flight time: a slow (or loaded) machine must not turn a
    # recorded frame into an inference-timeout hover, so the timeout is a day
    try:
        runner = PolicyRunner.from_network(net, info, envelope=meta.get("envelope"), frame_timeout=frame_timeout,
                                           max_faults=cfg["max_faults"], twist_scale=scale, input_shape=shape,
                                           inference_timeout=86400.0)
    except (KeyError, TypeError, ValueError) as err:  # the recording's envelope and Twist scale do not fit
        msg = str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)
        raise RecordingError(f"{recording}: its envelope and twist_scale do not fly {checkpoint}'s "
                             f"actions: {msg}") from None
    runner.checkpoint_path = checkpoint
    depth, stamps = _depth_frames(flight, cfg, runner)
    rows = replay(flight, runner, cfg["watchdog_hz"], cfg["every_frame"], depth, stamps, scale)
    out = Path(cfg["out"]) if cfg["out"] is not None else recording.with_name(recording.stem + "_replay")
    out.mkdir(parents=True, exist_ok=True)
    csv_path, png_path = out / "commands.csv", out / "commands.png"
    write_csv(rows, csv_path)
    drawn = cfg["plot"] and bool(rows)
    if drawn:
        plot(rows, png_path, f"{recording.name} replayed with {checkpoint}")
    decided = [r for r in rows if r["source"] == "frame" and r["rec_action"] != ""]
    agree = sum(r["action_index"] == r["rec_action"] for r in decided)
    agreement = agree / len(decided) if decided else math.nan
    statuses = {s: sum(r["status"] == s for r in rows) for s in ("ok", "hover", "land")}
    print(f"{recording}: {len(depth)} frames ({len(flight['rejected'])} refused in flight), "
          f"{len(rows)} commands ({statuses}), "
          f"{runner.dropped_frames} dropped, {runner.stats.history_resets} history resets")
    print(f"wrote {csv_path}" + (f" and {png_path}" if drawn else ""))
    print(f"replay_commands={len(rows)} agreement={agreement:.4f}")
    return {"rows": rows, "csv": csv_path, "png": png_path if drawn else None, "agreement": agreement,
            "runner": runner}


CONFIG_DIR = Path(__file__).resolve().parent / "config"  # absolute: the recipe also runs loaded as a file


@hydra.main(config_path=str(CONFIG_DIR), config_name="replay", version_base="1.3")
def hydra_main(cfg) -> None:
    keep_outcome(lambda c: replay_recording(validate("replay", c)))(cfg)  # the outcome leaves Hydra for main()


def main(argv=None) -> dict | None:
    """``argv``: the settings (default: ``sys.argv[1:]``), e.g. ``["recording=F.mcap", "checkpoint=P.pt"]``;
    returns :func:`replay_recording`'s result (None for ``--help``). A mistyped key or a value of the wrong
    type ends in one line before Hydra runs; a bad setting, recording or policy file is raised
    (``ConfigError``, ``RecordingError``, ``CheckpointError``: :func:`run` makes it one line)."""
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    check_command_line("replay", sys.argv[1:])  # unknown key ("did you mean"), wrong type: before Hydra
    return call_hydra(hydra_main)


def run(argv=None) -> int:
    """The command line: :func:`main`, with a bad setting, recording, checkpoint or file and Ctrl-C as one line
    (``error: <message>``, status 2; ``replay: interrupted``, status 130)."""
    from vertinav.cli import one_line_errors

    with one_line_errors("replay", extra=(RecordingError,)):
        main(argv)
    return 0


if __name__ == "__main__":
    sys.exit(run())
