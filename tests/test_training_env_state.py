"""The drones' state in a checkpoint: an env restored from it flies on exactly as the original does.

If the simulator gains state that :func:`vertinav.training.checkpoint.env_state` does not carry
(a new counter, integrator or generator in an object it does not read), these tests fail.
"""

from __future__ import annotations

import pytest
import torch

from vertinav.envs import make_env
from vertinav.policy import save_atomic, load_checkpoint
from vertinav.training.checkpoint import env_state, load_env_state

CFG = {"num_envs": 2, "sim": {"camera": {"height": 12, "width": 16}, "max_steps": 7,
                              "disturbance": {"force_std": 0.05, "time_constant": 1.0}},
       "depth_noise": {"scale_error": 0.1, "noise_std": 0.02, "hole_prob": 0.01}}


def _actions(n, seed):
    g = torch.Generator().manual_seed(seed)
    return torch.nn.functional.one_hot(torch.randint(0, 10, (n, 2), generator=g), 10)


def _fly(env, td, actions):
    out = []
    for a in actions:
        td["action"] = a
        step, td = env.step_and_maybe_reset(td)
        out.append(step.get("next").exclude("depth").clone())
    return out, td


@pytest.mark.parametrize("cfg", [CFG, {"num_envs": 2, "sim": {"camera": {"height": 12, "width": 16}, "max_steps": 5,
                                                              "dynamics": "kinematic"}}])
def test_a_restored_env_flies_on_bit_for_bit(cfg, tmp_path):
    a = make_env(cfg)
    a.set_seed(3)
    td = a.reset()
    _, td = _fly(a, td, _actions(23, 0))  # mid-episode for one drone, just reset for the other (max_steps 7)
    state, frames = env_state(a), a.transform.state_dict()
    save_atomic({"format": "vertinav-d3qn-1", "model": {}, "env": state, "frames": frames}, tmp_path / "s.pt")
    saved = load_checkpoint(tmp_path / "s.pt")  # through torch.save / weights_only loading, as a checkpoint does

    b = make_env(cfg)
    b.set_seed(99)  # another seed and another history: everything must come from the state
    b.reset()
    _fly(b, b.reset(), _actions(5, 1))
    load_env_state(b, saved["env"])
    b.transform.load_state_dict(saved["frames"])

    ahead = _actions(30, 2)  # long enough for episode ends: start poses are drawn from the restored generators
    want, _ = _fly(a, td.clone(), ahead)
    got, _ = _fly(b, td.clone(), ahead)
    assert sum(int(w["done"].sum()) for w in want) >= 2
    for t, (w, g) in enumerate(zip(want, got)):
        assert (w == g).all(), f"step {t}: {[k for k in w.keys(True, True) if not (w[k] == g[k]).all()]}"


def test_a_state_of_another_fleet_is_refused():
    a, b = make_env({**CFG, "num_envs": 2}), make_env({**CFG, "num_envs": 3})
    a.reset()
    b.reset()
    with pytest.raises(ValueError, match="2 drones, this env 3"):
        load_env_state(b, env_state(a))
