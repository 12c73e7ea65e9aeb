"""Records chosen trials of a batched evaluation to MCAP (and the first one to mp4)."""

from __future__ import annotations

from pathlib import Path

import torch

from vertinav.eval.recording import FlightRecording, write_recording


class TrialRecorder:
    """Called after every batched ``env.step``; keeps trials ``0..n-1`` until they end."""

    def __init__(self, prefix: str | Path, n_trials: int, map_name: str, actions, video: bool = True):
        self.prefix, self.n, self.map_name, self.video = Path(prefix), n_trials, map_name, video
        self.actions = actions
        self.steps: dict[int, list] = {i: [] for i in range(n_trials)}

    def __call__(self, td, active):
        nxt = td["next"]
        a = td["action"].float().argmax(-1)
        for i in range(min(self.n, td.batch_size[0])):
            if active[i]:
                self.steps[i].append((nxt["flight_time"][i, 0].item(), nxt["depth"][i].clone(), nxt["pose"][i].clone(),
                                      int(a[i]), float(nxt["reward"][i]), {k: float(v[i]) for k, v in
                                                                           nxt["reward_terms"].items()},
                                      nxt["lidar"][i].clone()))

    def close(self) -> list[Path]:
        written = []
        names = [act.name for act in self.actions]
        for i, steps in self.steps.items():
            if not steps:
                continue
            rec = FlightRecording(
                time=torch.tensor([s[0] for s in steps], dtype=torch.float64),
                depth=torch.stack([s[1] for s in steps]), pose=torch.stack([s[2] for s in steps]),
                action=torch.tensor([s[3] for s in steps]), action_names=names,
                command=torch.tensor([[self.actions[s[3]].vx, self.actions[s[3]].wz, self.actions[s[3]].vz]
                                      for s in steps]),
                reward=torch.tensor([s[4] for s in steps]),
                terms={k: torch.tensor([s[5][k] for s in steps]) for k in steps[0][5]},
                lidar=torch.stack([s[6] for s in steps]),
                metadata={"map": self.map_name, "trial": str(i)},
            )
            path = self.prefix.parent / f"{self.prefix.name}_trial{i}.mcap"
            write_recording(path, rec)
            written.append(path)
            if self.video and i == 0:
                from vertinav.eval.video import write_trial_video

                write_trial_video(path.with_suffix(".mp4"), rec, self.map_name)
        return written
