"""The plain state of what a training run holds, as tensors and numbers, and back.

The RNG states (torch, numpy, python), the scalar / array / generator attributes of an object
(:func:`plain_state`), every simulated drone of the train env (MuJoCo integration state, controller,
disturbance, the simulator's counters and numpy generator), the collector's carrier and frame stacks
and the n-step window of the replay pipeline; :func:`to_cpu` for the learner's tensors. Nothing is
beyond what ``torch.load(weights_only=True)`` accepts: tensors, numbers, strings, lists and dicts.
:class:`vertinav.training.checkpoint.TrainState` puts them into a checkpoint.
"""

from __future__ import annotations

import random

import mujoco
import numpy as np
import torch
from tensordict import TensorDict


# ------------------------------------------------------------------------------------------- RNG
def rng_state() -> dict:
    np_state = np.random.get_state()
    return {"torch": torch.get_rng_state(), "python": list(random.getstate()[1]), "python_pos": random.getstate()[2],
            "numpy_keys": torch.from_numpy(np_state[1].astype(np.int64)), "numpy_pos": int(np_state[2])}


def set_rng_state(state: dict):
    torch.set_rng_state(state["torch"])
    random.setstate((3, tuple(state["python"]), state["python_pos"]))
    np.random.set_state(("MT19937", state["numpy_keys"].numpy().astype(np.uint32), state["numpy_pos"], 0, 0.0))


# --------------------------------------------------------------------- plain attributes of an object
_SCALARS = (bool, int, float, str, type(None))


def plain_state(obj) -> dict:
    """The scalar, array and numpy-generator attributes of ``obj`` (counters, integrators, RNGs).

    Caches, configs held as containers and sub-objects are left out; what they hold is rebuilt
    from the config. ``load_plain_state`` puts the values back.
    """
    out = {}
    for name, value in vars(obj).items():
        if isinstance(value, _SCALARS) or isinstance(value, (np.integer, np.floating, np.bool_)):
            out[name] = value.item() if isinstance(value, np.generic) else value
        elif isinstance(value, np.ndarray):
            out[name] = {"ndarray": torch.from_numpy(np.array(value)), "dtype": str(value.dtype)}
        elif isinstance(value, np.random.Generator):
            out[name] = {"generator": value.bit_generator.state}
    return out


def load_plain_state(obj, state: dict):
    for name, value in state.items():
        if isinstance(value, dict) and "generator" in value:
            gen = np.random.default_rng()
            gen.bit_generator.state = value["generator"]
            setattr(obj, name, gen)
        elif isinstance(value, dict) and "ndarray" in value:
            setattr(obj, name, value["ndarray"].numpy().astype(value["dtype"]).copy())
        else:
            setattr(obj, name, value)


# ----------------------------------------------------------------------------------- the drones
def _to_tensors(value):
    """An observation dict (numpy arrays, floats, nested dicts) as tensors and numbers, and back."""
    if isinstance(value, np.ndarray):
        return {"ndarray": torch.from_numpy(np.array(value)), "dtype": str(value.dtype)}
    if isinstance(value, dict):
        return {"dict": {k: _to_tensors(v) for k, v in value.items()}}
    if isinstance(value, np.generic):
        return value.item()
    return value


def _from_tensors(value):
    if isinstance(value, dict) and "ndarray" in value:
        return value["ndarray"].numpy().astype(value["dtype"]).copy()
    if isinstance(value, dict) and "dict" in value:
        return {k: _from_tensors(v) for k, v in value["dict"].items()}
    return value


_MJ_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def simulator_state(sim) -> dict:
    """One drone: MuJoCo's integration state, the controller, the disturbance and the simulator's
    counters and numpy generator (start poses and their noise are drawn from it)."""
    mj = np.empty(mujoco.mj_stateSize(sim.model, _MJ_STATE))
    mujoco.mj_getState(sim.model, sim.data, mj, _MJ_STATE)
    state = {"mujoco": torch.from_numpy(mj), "sim": plain_state(sim), "controller": plain_state(sim.controller)}
    if getattr(sim, "disturbance", None) is not None:
        state["disturbance"] = plain_state(sim.disturbance)
    return state


def load_simulator_state(sim, state: dict):
    mj = state["mujoco"].numpy()
    if mj.shape[0] != mujoco.mj_stateSize(sim.model, _MJ_STATE):
        raise ValueError("the checkpoint's drone state does not fit this world (another map or drone)")
    mujoco.mj_setState(sim.model, sim.data, mj, _MJ_STATE)
    load_plain_state(sim, state["sim"])
    load_plain_state(sim.controller, state["controller"])
    if "disturbance" in state and getattr(sim, "disturbance", None) is not None:
        load_plain_state(sim.disturbance, state["disturbance"])


def env_state(env) -> dict | None:
    """Every drone of a ``TransformedEnv(DroneNavEnv)`` and the transforms' plain attributes.

    ``None`` for envs in other processes (``env.num_workers > 1``): those resume re-seeded instead.
    """
    from vertinav.envs.drone_env import DroneNavEnv

    base = getattr(env, "base_env", env)
    if not isinstance(base, DroneNavEnv):
        return None
    return {"sims": [simulator_state(s) for s in base.sims],
            "last": [_to_tensors(obs) for obs in base._last],
            "transforms": [plain_state(t) for t in getattr(env, "transform", [])]}


def load_env_state(env, state: dict):
    base = getattr(env, "base_env", env)
    if len(state["sims"]) != len(base.sims):
        raise ValueError(f"the checkpoint flew {len(state['sims'])} drones, this env {len(base.sims)}")
    for sim, s in zip(base.sims, state["sims"]):
        load_simulator_state(sim, s)
    base._last = [_from_tensors(obs) for obs in state["last"]]
    for t, s in zip(getattr(env, "transform", []), state["transforms"]):
        load_plain_state(t, s)


# --------------------------------------------------------------------------------- the collector
def _td_state(td: TensorDict | None) -> dict | None:
    if td is None:
        return None
    return {"data": td.to_dict(), "batch_size": list(td.batch_size)}


def _td_from_state(state: dict | None) -> TensorDict | None:
    if state is None:
        return None
    return TensorDict(state["data"], batch_size=state["batch_size"])


def collector_state(collector) -> dict:
    """What the collector steps next: its carrier tensordict (current observations, running episode
    returns) and the env transforms' buffers (the frame stacks). Its frame count is the run's counter."""
    return {"transforms": collector.env.transform.state_dict(), "carrier": _td_state(collector._carrier)}


def load_collector_state(collector, state: dict):
    collector.env.transform.load_state_dict(state["transforms"])
    collector._carrier.update(_td_from_state(state["carrier"]))


def multistep_state(n_step) -> dict | None:
    """The n-step window of TorchRL's ``MultiStepTransform``: each drone's last n steps, not yet stored."""
    return None if n_step is None else _td_state(n_step._buffer)


def load_multistep_state(n_step, state: dict | None):
    if n_step is not None:
        n_step._buffer = _td_from_state(state)


def to_cpu(obj):
    """``obj`` with every tensor in it (nested dicts, lists, tuples) on the CPU: a checkpoint written by a
    CUDA learner reads, hashes and resumes the same on any machine (CPU tensors are returned as they are)."""
    if isinstance(obj, torch.Tensor):
        return obj.cpu()
    if isinstance(obj, dict):
        out = type(obj)((k, to_cpu(v)) for k, v in obj.items())
        if hasattr(obj, "_metadata"):  # a module state_dict's version records
            out._metadata = obj._metadata
        return out
    if isinstance(obj, (list, tuple)):
        return type(obj)(to_cpu(v) for v in obj)
    return obj
