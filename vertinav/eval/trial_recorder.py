"""Records chosen trials of a batched evaluation (and the first one to mp4).

Each trial is written in vertinav's one flight format (``vertinav.deploy.recording``:
MCAP of ROS 1 messages), the same as a real flight's: depth, pose, action,
the commanded velocity, status, plus the simulator's reward and its terms, the
Lidar summaries and the reward zone. ``recipes/replay.py`` replays it and
Foxglove opens it.

Every decision ``k`` of a trial is one entry, stamped with its frame's flight time ``t_k``: the depth
frame the policy chose on, the pose, Lidar summaries and zone that came with that frame, and the action
chosen on it (``/vertinav/action``, ``/vertinav/command``). The reward that action earned and its terms
arrive with the next frame, so they are stamped ``t_{k+1}``: a trial's last reward (its collision
included) is recorded, its last frame, on which no action was chosen, is not. A replay of the frames
through the same policy decides, frame by frame, the recorded actions.
"""

from __future__ import annotations

from pathlib import Path

from vertinav.deploy.recording import FlightRecorder, read_flight


class TrialRecorder:
    """Called after every batched ``env.step``; keeps trials ``0..n-1`` until they end.

    ``actions``: the env's action list (``NavSimulator.actions``), whose speeds the commands are.
    ``metadata``: more settings for the recording's ``vertinav`` record (method, checkpoint, the env's
    ``control_hz``, ``camera``, ...).
    """

    def __init__(self, prefix: str | Path, n_trials: int, map_name: str, actions, video: bool = True,
                 metadata: dict | None = None):
        self.prefix, self.n, self.map_name, self.video = Path(prefix), n_trials, map_name, video
        self.actions = actions
        self.metadata = dict(metadata or {})
        self.steps: dict[int, list] = {i: [] for i in range(n_trials)}

    def __call__(self, td, active):
        """One batched step: ``td`` holds the frames the actions were chosen on (the root), the actions, and
        the step's outcome (``"next"``); ``active[i]``: trial ``i`` was still flying before the step."""
        nxt = td["next"]
        a = td["action"].float().argmax(-1)
        for i in range(min(self.n, td.batch_size[0])):
            if active[i]:
                self.steps[i].append({
                    "time": float(td["flight_time"][i, 0]), "depth": td["depth"][i].numpy().copy(),
                    "pose": td["pose"][i].numpy().copy(), "action": int(a[i]),
                    "lidar": td["lidar"][i].numpy().copy(), "zone": int(td["zone"][i]),
                    "reward_time": float(nxt["flight_time"][i, 0]), "reward": float(nxt["reward"][i]),
                    "terms": {k: float(v[i]) for k, v in nxt["reward_terms"].items()}})

    def write(self, path: Path, steps: list[dict], trial: int):
        """Write one trial's entries: ``time``, ``depth``, ``pose``, ``action`` (its index into ``actions``),
        ``lidar``, ``zone``, ``reward``, ``terms`` and optionally ``reward_time`` (default ``time``)."""
        from vertinav.envs.rewards.paper import ZONE_NAMES

        metadata = {"source": "evaluation", "map": self.map_name, "trial": trial,
                    "action_names": [act.name for act in self.actions], "zone_names": list(ZONE_NAMES),
                    **self.metadata}
        with FlightRecorder(path, metadata=metadata) as rec:
            for s in steps:
                t, act = s["time"], self.actions[s["action"]]
                rec.write_depth(t, s["depth"])
                rec.write_pose(t, s["pose"])
                rec.write_velocity(t, act.vx, act.wz, act.vz)
                rec.write_action(t, s["action"], "ok")
                rec.write_reward(s.get("reward_time", t), s["reward"], s["terms"])
                rec.write_lidar(t, s["lidar"])
                rec.write_zone(t, s["zone"])

    def close(self) -> list[Path]:
        written = []
        for i, steps in self.steps.items():
            if not steps:
                continue
            path = self.prefix.parent / f"{self.prefix.name}_trial{i}.mcap"
            self.write(path, steps, i)
            written.append(path)
            if self.video and i == 0:
                from vertinav.eval.video import write_trial_video

                write_trial_video(path.with_suffix(".mp4"), read_flight(path), self.map_name)
        return written
