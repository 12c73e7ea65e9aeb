"""Training checkpoints: everything an exact resume restores, as plain tensors and numbers.

A checkpoint is the policy file of :mod:`vertinav.policy` (atomic ``save_atomic``, ``weights_only``
``load_checkpoint``) with the training state added: target network, optimizer, exploration, target
updater, counters, the RNG states (torch, numpy, python), the collector's rollout state (its carrier
tensordict, frame count, the env transforms' buffers), the state of every simulated drone (MuJoCo
integration state, controller, the simulator's own numpy generator, episode counters), the n-step
window of the replay pipeline and the metrics window of the logger. Nothing is pickled beyond
what ``torch.load(weights_only=True)`` accepts: tensors, numbers, strings, lists and dicts.
"""

from __future__ import annotations

import contextlib
import random
import warnings
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import torch
from tensordict import TensorDict

from vertinav.errors import TrainingError, describe_os_error
from vertinav.policy import FORMAT, CheckpointError, export_policy, load_checkpoint, save_atomic
from vertinav.training.replay import dump_buffer, load_buffer, prune_dumps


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


# ----------------------------------------------------------------------------------- finiteness
def check_finite(module: torch.nn.Module, what: str):
    """A :class:`TrainingError` naming the first parameter or buffer that holds NaN or inf."""
    for name, tensor in [*module.named_parameters(), *module.named_buffers()]:
        if tensor.is_floating_point() and not torch.isfinite(tensor).all():
            raise TrainingError(f"{what}: {name} holds NaN or inf values")


# ------------------------------------------------------------------------- checking before loading
# A checkpoint's content hash proves the file is the one written, not that its values fit this run:
# a resealed file could hold an Adam moment of another shape (the fused kernel then reads past the
# tensor), an RNG state of another size, a drone state of another world, a counter that is a string.
# ``check_learner_state`` and ``check_rollout_state`` compare every value with what will consume it
# -- the freshly built modules, optimizer, generators, env and collector of this config -- before
# anything is loaded into them; a mismatch is a CheckpointError naming the key.
MAX_COUNT = 2 ** 62  # frames, updates, episodes
COUNTERS = ("frames", "updates", "episodes")


def _error(path, key: str, text: str):
    from vertinav.policy import CheckpointError

    return CheckpointError(f"checkpoint {path}: {key}: {text}; the file does not fit this run (resealed or "
                           "from other code): start over with checkpoint.resume=false checkpoint.overwrite=true, "
                           "or give this run another folder with name=NEW_NAME")


def _kind(value) -> str:
    if isinstance(value, torch.Tensor):
        return f"a {str(value.dtype).replace('torch.', '')} tensor of shape {tuple(value.shape)}"
    if value is None:
        return "null"
    text = repr(value)
    return f"a {type(value).__name__} ({text if len(text) <= 40 else text[:37] + '...'})"


def _check_tensor(saved, want: torch.Tensor, key: str, path):
    if not isinstance(saved, torch.Tensor) or saved.dtype != want.dtype or tuple(saved.shape) != tuple(want.shape) \
            or saved.layout != torch.strided:
        raise _error(path, key, f"{_kind(saved)} where this run needs {_kind(want)}")


def _check_scalar(saved, want, key: str, path):
    if want is None:  # no type to compare with: any plain value
        ok = isinstance(saved, _SCALARS)
    elif isinstance(want, bool):
        ok = isinstance(saved, bool)
    elif isinstance(want, int):
        ok = isinstance(saved, int) and not isinstance(saved, bool)
    elif isinstance(want, float):
        ok = isinstance(saved, (int, float)) and not isinstance(saved, bool)
    elif isinstance(want, str):
        ok = isinstance(saved, str)
    else:
        ok = type(saved) is type(want)
    if not ok:
        need = "a number, string or null" if want is None else f"a {type(want).__name__}"
        raise _error(path, key, f"{_kind(saved)} where this run needs {need}")


def _check_generator(saved, want: dict, key: str, path):
    state = saved.get("generator") if isinstance(saved, dict) else None
    try:
        if not isinstance(state, dict) or state.get("bit_generator") != want["generator"].get("bit_generator"):
            raise ValueError
        np.random.default_rng().bit_generator.state = state
    except (ValueError, TypeError, KeyError, OverflowError):
        raise _error(path, key, f"not a {want['generator'].get('bit_generator')} generator state") from None


def check_like(saved, want, key: str, path):
    """``saved`` has the structure of ``want``: the same keys, list lengths, tensor dtypes and shapes, scalar types."""
    if isinstance(want, torch.Tensor):
        _check_tensor(saved, want, key, path)
    elif isinstance(want, dict) and "generator" in want:
        _check_generator(saved, want, key, path)
    elif isinstance(want, dict):
        if not isinstance(saved, dict):
            raise _error(path, key, f"{_kind(saved)} where this run needs a mapping")
        missing = [str(k) for k in want if k not in saved]
        extra = [repr(k) for k in saved if k not in want]
        if missing or extra:
            raise _error(path, key, ", ".join(filter(None, [missing and f"no {', '.join(missing[:4])}",
                                                            extra and f"unknown {', '.join(extra[:4])}"])))
        if "ndarray" in want and saved.get("dtype") != want.get("dtype"):
            raise _error(path, f"{key}.dtype", f"{saved.get('dtype')!r} where this run needs {want.get('dtype')!r}")
        for k in want:
            check_like(saved[k], want[k], f"{key}.{k}", path)
    elif isinstance(want, (list, tuple)):
        if not isinstance(saved, (list, tuple)) or len(saved) != len(want):
            what = f"{len(saved)} entries" if isinstance(saved, (list, tuple)) else _kind(saved)
            raise _error(path, key, f"{what} where this run needs {len(want)}")
        for i, (s, w) in enumerate(zip(saved, want)):
            check_like(s, w, f"{key}[{i}]", path)
    else:
        _check_scalar(saved, want, key, path)


def check_plain_state(obj, saved, key: str, path):
    """``saved`` fits ``load_plain_state(obj, saved)``: every name an attribute of ``obj`` with a value of its kind.

    A name ``obj`` does not have yet is accepted only as a plain number, string or null that shadows
    nothing of its class; an attribute holding an object (a cache) may only be reset to null.
    """
    if not isinstance(saved, dict):
        raise _error(path, key, f"{_kind(saved)} where this run needs a mapping of attributes")
    current = plain_state(obj)
    attrs = vars(obj)
    for name, value in saved.items():
        where = f"{key}.{name}"
        if not isinstance(name, str) or not name.isidentifier() or name.startswith("__"):
            raise _error(path, key, f"{name!r} is not an attribute name")
        if name in current:
            if current[name] is None:
                if isinstance(value, dict) and "generator" in value:
                    raise _error(path, where, "a generator where this run holds null")
                if isinstance(value, dict) and "ndarray" in value:
                    if not isinstance(value.get("ndarray"), torch.Tensor) or not isinstance(value.get("dtype"), str):
                        raise _error(path, where, "not an array")
                    continue
            check_like(value, current[name], where, path)
        elif name in attrs:  # an object (a cache, a parent): only a reset to null is plain
            if value is not None:
                raise _error(path, where, f"{_kind(value)} where this run holds a {type(attrs[name]).__name__}")
        elif hasattr(type(obj), name) or not isinstance(value, _SCALARS):
            raise _error(path, where, f"not an attribute of this {type(obj).__name__}")


def check_rng_state(state, path, key: str = "rng"):
    """The RNG states of :func:`rng_state`, each one tried on a generator of its own (the global ones untouched)."""
    want = {"torch": torch.get_rng_state(), "python": None, "python_pos": None, "numpy_keys": None, "numpy_pos": None}
    if not isinstance(state, dict) or set(state) != set(want):
        got = sorted(map(str, state)) if isinstance(state, dict) else _kind(state)
        raise _error(path, key, f"{got} where this run needs the keys {sorted(want)}")
    _check_tensor(state["torch"], want["torch"], f"{key}.torch", path)
    try:
        torch.Generator().set_state(state["torch"])
    except (RuntimeError, ValueError) as err:
        raise _error(path, f"{key}.torch", f"not a torch generator state ({str(err).splitlines()[0][:80]})") from None
    py, pos = state["python"], state["python_pos"]
    if not isinstance(py, (list, tuple)) or len(py) != 625 \
            or any(isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 2 ** 32 for v in py) \
            or not 0 <= py[-1] <= 624:
        raise _error(path, f"{key}.python", "not 625 integers in [0, 2**32) ending in a position <= 624 "
                     f"({len(py) if isinstance(py, (list, tuple)) else _kind(py)})")
    if pos is not None and (isinstance(pos, bool) or not isinstance(pos, (int, float))):
        raise _error(path, f"{key}.python_pos", f"{_kind(pos)} where this run needs null or a number")
    keys, npos = state["numpy_keys"], state["numpy_pos"]
    _check_tensor(keys, torch.zeros(624, dtype=torch.int64), f"{key}.numpy_keys", path)
    if bool(((keys < 0) | (keys >= 2 ** 32)).any()):
        raise _error(path, f"{key}.numpy_keys", "values outside [0, 2**32)")
    if isinstance(npos, bool) or not isinstance(npos, int) or not 0 <= npos <= 624:
        raise _error(path, f"{key}.numpy_pos", f"{_kind(npos)} where this run needs an integer in [0, 624]")
    try:
        random.Random().setstate((3, tuple(py), pos))
        np.random.RandomState().set_state(("MT19937", keys.numpy().astype(np.uint32), npos, 0, 0.0))
    except (ValueError, TypeError, OverflowError) as err:
        raise _error(path, key, f"not a generator state ({err})") from None


def check_counters(counters, path, key: str = "counters"):
    """``frames``, ``updates`` and ``episodes``: integers in [0, 2**62], no other key."""
    if not isinstance(counters, dict) or set(counters) != set(COUNTERS):
        got = sorted(map(str, counters)) if isinstance(counters, dict) else _kind(counters)
        raise _error(path, key, f"{got} where this run needs the keys {list(COUNTERS)}")
    for name in COUNTERS:
        v = counters[name]
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= MAX_COUNT:
            raise _error(path, f"{key}.{name}", f"{_kind(v)} where this run needs an integer in [0, 2**62]")


def _check_optimizer(saved, optimizer: torch.optim.Optimizer, path, key: str = "optimizer"):
    """Adam's state: per parameter a step (a 0-d float tensor >= 0) and moments of that parameter's
    dtype and shape (finite, the second ones >= 0); the parameter groups of this optimizer."""
    fresh = optimizer.state_dict()
    if not isinstance(saved, dict) or set(saved) != {"state", "param_groups"}:
        raise _error(path, key, f"{_kind(saved) if not isinstance(saved, dict) else sorted(map(str, saved))} "
                     "where this run needs an optimizer state (state, param_groups)")
    groups = saved["param_groups"]
    if not isinstance(groups, (list, tuple)) or len(groups) != len(fresh["param_groups"]):
        raise _error(path, f"{key}.param_groups", f"{_kind(groups)} where this run needs "
                     f"{len(fresh['param_groups'])} parameter groups")
    params = {}
    for g, (sg, fg, live) in enumerate(zip(groups, fresh["param_groups"], optimizer.param_groups)):
        where = f"{key}.param_groups[{g}]"
        if not isinstance(sg, dict) or list(sg.get("params", ())) != list(fg["params"]):
            raise _error(path, where, f"parameters {_kind(sg.get('params') if isinstance(sg, dict) else sg)} "
                         f"where this run's optimizer has {len(fg['params'])} ({fg['params'][:3]}...)")
        check_like({k: v for k, v in sg.items() if k != "params"}, {k: v for k, v in fg.items() if k != "params"},
                   where, path)
        for name in ("lr", "eps", "weight_decay"):
            v = sg.get(name)
            if isinstance(v, (int, float)) and not (np.isfinite(v) and v >= 0):
                raise _error(path, f"{where}.{name}", f"{v!r} where this run needs a finite number >= 0")
        betas = sg.get("betas")
        if isinstance(betas, (list, tuple)) and not all(isinstance(b, (int, float)) and 0 <= b < 1 for b in betas):
            raise _error(path, f"{where}.betas", f"{betas!r} where this run needs numbers in [0, 1)")
        params.update({i: (p, bool(sg.get("amsgrad"))) for i, p in zip(fg["params"], live["params"])})
    state = saved["state"]
    if not isinstance(state, dict):
        raise _error(path, f"{key}.state", f"{_kind(state)} where this run needs a mapping")
    adam = isinstance(optimizer, torch.optim.Adam)
    for idx, entry in state.items():
        where = f"{key}.state.{idx}"
        if isinstance(idx, bool) or idx not in params:
            raise _error(path, where, f"no parameter {idx!r} in this run's optimizer (0..{len(params) - 1})")
        param, amsgrad = params[idx]
        if not isinstance(entry, dict):
            raise _error(path, where, f"{_kind(entry)} where this run needs a mapping")
        if adam:
            need = {"step", "exp_avg", "exp_avg_sq", *(["max_exp_avg_sq"] if amsgrad else [])}
            if set(entry) != need:
                raise _error(path, where, f"keys {sorted(map(str, entry))} where Adam needs {sorted(need)}")
        for name, value in entry.items():
            if name == "step":
                if not isinstance(value, torch.Tensor) or value.shape != () or not value.is_floating_point() \
                        or not bool(torch.isfinite(value)) or float(value) < 0:
                    raise _error(path, f"{where}.step", f"{_kind(value)} where this run needs a 0-d float tensor >= 0")
                continue
            want = torch.empty(param.shape, dtype=param.dtype)
            _check_tensor(value, want, f"{where}.{name}", path)
            if not bool(torch.isfinite(value).all()):
                raise _error(path, f"{where}.{name}", "holds NaN or infinite values")
            if name in ("exp_avg_sq", "max_exp_avg_sq") and bool((value < 0).any()):
                raise _error(path, f"{where}.{name}", "holds negative values (a second moment is >= 0)")


def check_learner_state(ckpt: dict, path, *, net, loss_module, exploration, optimizer, target_updater, window):
    """The learner's part of a training checkpoint against this run's freshly built learner (nothing loaded)."""
    check_counters(ckpt.get("counters"), path)
    for key, module in (("loss", loss_module), ("exploration", exploration), ("model", net)):
        check_like(ckpt.get(key), dict(module.state_dict()), key, path)
    _check_optimizer(ckpt.get("optimizer"), optimizer, path)
    check_plain_state(target_updater, ckpt.get("target_updater", {}), "target_updater", path)
    check_rng_state(ckpt.get("rng"), path)
    saved = ckpt.get("window", window)
    if not isinstance(saved, dict) or set(saved) != set(window):
        got = sorted(map(str, saved)) if isinstance(saved, dict) else _kind(saved)
        raise _error(path, "window", f"{got} where this run logs {sorted(window)}")
    for name, values in saved.items():
        if not isinstance(values, list) or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in values):
            raise _error(path, f"window.{name}", "not a list of numbers")
    buffer = ckpt.get("buffer")
    if buffer is not None and not isinstance(buffer, dict):
        raise _error(path, "buffer", f"{_kind(buffer)} where this run needs null or a buffer dump's record")


def _check_env_state(saved, env, path, key: str = "env"):
    from vertinav.envs.drone_env import DroneNavEnv

    base = getattr(env, "base_env", env)
    if not isinstance(base, DroneNavEnv):
        raise _error(path, key, "the drones' state of one env, where this run's env is in other processes")
    if not isinstance(saved, dict) or set(saved) != {"sims", "last", "transforms"}:
        raise _error(path, key, f"{_kind(saved) if not isinstance(saved, dict) else sorted(map(str, saved))} where "
                     "this run needs the drones' state (sims, last, transforms)")
    sims, last, transforms = saved["sims"], saved["last"], saved["transforms"]
    for name, value, n in (("sims", sims, len(base.sims)), ("last", last, len(base.sims)),
                           ("transforms", transforms, len(getattr(env, "transform", [])))):
        if not isinstance(value, (list, tuple)) or len(value) != n:
            what = f"{len(value)} entries" if isinstance(value, (list, tuple)) else _kind(value)
            raise _error(path, f"{key}.{name}", f"{what} where this run flies {n}")
    for i, (sim, s) in enumerate(zip(base.sims, sims)):
        where = f"{key}.sims[{i}]"
        has_disturbance = getattr(sim, "disturbance", None) is not None
        need = {"mujoco", "sim", "controller", *(["disturbance"] if has_disturbance else [])}
        if not isinstance(s, dict) or not need <= set(s) <= need | {"disturbance"}:
            raise _error(path, where, f"{_kind(s) if not isinstance(s, dict) else sorted(map(str, s))} where this "
                         f"run needs {sorted(need)}")
        size = mujoco.mj_stateSize(sim.model, _MJ_STATE)
        _check_tensor(s["mujoco"], torch.zeros(size, dtype=torch.float64), f"{where}.mujoco", path)
        if not bool(torch.isfinite(s["mujoco"]).all()):
            raise _error(path, f"{where}.mujoco", "holds NaN or infinite values")
        check_plain_state(sim, s["sim"], f"{where}.sim", path)
        check_plain_state(sim.controller, s["controller"], f"{where}.controller", path)
        if has_disturbance and "disturbance" in s:
            check_plain_state(sim.disturbance, s["disturbance"], f"{where}.disturbance", path)
    for i, (obs, s) in enumerate(zip(base._last, last)):
        if obs is not None:
            check_like(s, _to_tensors(obs), f"{key}.last[{i}]", path)
    for i, (t, s) in enumerate(zip(getattr(env, "transform", []), transforms)):
        check_plain_state(t, s, f"{key}.transforms[{i}]", path)


def _check_td_state(saved, key: str, path) -> tuple[dict, list]:
    if not isinstance(saved, dict) or set(saved) != {"data", "batch_size"} or not isinstance(saved["data"], dict):
        raise _error(path, key, f"{_kind(saved)} where this run needs a tensordict (data, batch_size)")
    batch = saved["batch_size"]
    if not isinstance(batch, (list, tuple)) or any(isinstance(b, bool) or not isinstance(b, int) or b < 0
                                                   for b in batch):
        raise _error(path, f"{key}.batch_size", f"{_kind(batch)} where this run needs a list of sizes")
    return saved["data"], list(batch)


def _flat(tree: dict, prefix=()) -> dict:
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(_flat(v, (*prefix, k)))
        else:
            out[(*prefix, k)] = v
    return out


def _action_like(saved, want: torch.Tensor, dtypes) -> torch.Tensor:
    """The template of an action: the policy's dtype, or the action spec's (random actions before learning)."""
    if isinstance(saved, torch.Tensor) and saved.dtype in dtypes and saved.dtype != want.dtype:
        return torch.empty(want.shape, dtype=saved.dtype)
    return want


def _check_n_step(saved, n_step, step, path, action_dtypes=(), key: str = "n_step"):
    """``step``: one step of this run's drones as the collector hands it to the replay pipeline."""
    if n_step is None or saved is None:
        return  # no n-step transform (loss.n_steps=1): nothing is loaded; an empty window
    data, batch = _check_td_state(saved, key, path)
    drones = int(step.batch_size[0])
    if len(batch) != 2 or batch[0] != drones or not 1 <= batch[1] <= n_step.n_steps:
        raise _error(path, f"{key}.batch_size", f"{batch} where this run needs [{drones}, 1..{n_step.n_steps}]")
    from vertinav.training.collectors import STORED_KEYS

    want = {k if isinstance(k, tuple) else (k,): step.get(k) for k in STORED_KEYS}
    got = _flat(data)
    want[("action",)] = _action_like(got.get(("action",)), want[("action",)], action_dtypes)
    if set(got) != set(want):
        raise _error(path, f"{key}.data", f"keys {sorted('.'.join(k) for k in got)} where this run stores "
                     f"{sorted('.'.join(k) for k in want)}")
    for k, w in want.items():
        _check_tensor(got[k], torch.empty((*batch, *w.shape[1:]), dtype=w.dtype), f"{key}.data.{'.'.join(k)}", path)


def _probe_step(env, collector, policy, device):
    """What the collector holds after a step, built without stepping: its carrier (this run's observations)
    with the policy's outputs (one greedy-or-random choice on a copy) and the env's ``next`` entries."""
    carrier = collector._carrier.clone()
    with torch.no_grad():
        out = policy(carrier.to(device)).to("cpu")
    fake = env.fake_tensordict()
    fake = fake.reshape(-1) if fake.batch_size else fake.unsqueeze(0)
    out.set("next", fake.get("next").clone())
    return out


def check_rollout_state(ckpt: dict, path, *, env, collector, n_step, policy, device="cpu"):
    """The drones, the collector's carrier and frame stacks and the n-step window, against this run's
    env, collector and policy (built, not yet loaded): the same drones, worlds, keys, dtypes and shapes.

    The torch generator is drawn from (the probe's random choice); the checkpoint's state replaces it later.
    """
    saved = ckpt.get("env")
    if saved is None:
        return  # nothing of the rollout is resumed: the env starts new episodes
    _check_env_state(saved, env, path)
    step = _probe_step(env, collector, policy, device)
    want = collector_state(collector)
    want["carrier"] = _td_state(step.exclude("next"))
    # actions of the policy, or random ones of the action spec (before learning starts)
    action_dtypes = (step.get("action").dtype, env.action_spec.dtype)
    saved_collector = ckpt.get("collector")
    if isinstance(saved_collector, dict) and isinstance(saved_collector.get("carrier"), dict):
        data = saved_collector["carrier"].get("data")
        if isinstance(data, dict):  # the policy's outputs are there once the collector has stepped
            want_data = want["carrier"]["data"]
            for k in ("action", "action_value", "chosen_action_value"):
                if k not in data:
                    want_data.pop(k, None)
            if "action" in want_data:
                want_data["action"] = _action_like(data.get("action"), want_data["action"], action_dtypes)
    check_like(saved_collector, want, "collector", path)
    _check_n_step(ckpt.get("n_step"), n_step, step, path, action_dtypes)


# ---------------------------------------------------------------------------------------- maps
def map_hashes(env_cfg) -> dict[str, str]:
    """``{map as the config names it: SHA-256 of its content}`` for every training map of ``env.env.map``.

    The content is the map's YAML data (a file's, by name or path) or the generated map of
    ``procedural:<seed>``, hashed as canonical JSON: an edit of the world changes it, a comment does not.
    """
    import hashlib
    import json

    from vertinav.envs.maps import MAPS_DIR, NAME_RE, parse_seed, read_map_file

    value = env_cfg.get("map", "train") if hasattr(env_cfg, "get") else env_cfg
    names = [value] if isinstance(value, str) else list(value or [])
    out = {}
    for name in map(str, names):
        if name.startswith("procedural:"):
            from vertinav.envs.procedural import generate_map

            data = generate_map(parse_seed(name))
        elif name.lower().endswith((".yaml", ".yml")):
            data = read_map_file(name)
        elif NAME_RE.fullmatch(name) and (MAPS_DIR / f"{name}.yaml").is_file():
            data = read_map_file(MAPS_DIR / f"{name}.yaml")
        else:
            continue  # an unknown map: building the env names it
        text = json.dumps(data, sort_keys=True, default=str, separators=(",", ":"))
        out[name] = hashlib.sha256(text.encode()).hexdigest()
    return out


def map_file(name: str) -> str:
    """Where a map of ``env.env.map`` is read from (its name for ``procedural:<seed>``)."""
    from vertinav.envs.maps import MAPS_DIR

    if name.startswith("procedural:") or name.lower().endswith((".yaml", ".yml")):
        return name
    return str(MAPS_DIR / f"{name}.yaml")


def changed_maps(saved, now: dict[str, str], path) -> list[str]:
    """The maps of ``now`` whose content differs from the hashes ``saved`` in the checkpoint (none saved: none)."""
    if saved is None:
        return []  # a checkpoint from before maps were hashed: nothing to compare
    if not isinstance(saved, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in saved.items()):
        raise _error(path, "maps", f"{_kind(saved)} where this run needs {{map: sha256}}")
    return [name for name, digest in now.items() if name in saved and saved[name] != digest]


# ------------------------------------------------------------------------------------- writing
def describe_write_error(err: BaseException, path) -> str:
    """Why writing ``path`` failed, in a few words: the OS error, or torch's writer with the free space left."""
    import shutil
    from pathlib import Path

    if isinstance(err, OSError):
        return describe_os_error(err)
    first = (str(err).strip().splitlines() or [type(err).__name__])[0]
    first = first[:160] + ("..." if len(first) > 160 else "")
    try:
        free = shutil.disk_usage(Path(path).parent).free
        room = f"; {free} bytes free on its file system" + (" (the disk is full?)" if free < (64 << 20) else "")
    except OSError:
        room = ""
    return f"torch's writer failed ({first}){room}"


@contextlib.contextmanager
def checkpoint_write(path):
    """Around writing a checkpoint: a failed write (full disk, read-only or vanished folder, torch's writer)
    becomes a :class:`TrainingError` naming the file and the cause. The write is atomic
    (:func:`vertinav.policy.save_atomic`): the previous checkpoint, if any, is left as it was."""
    from pathlib import Path

    from vertinav.policy import CheckpointError

    try:
        yield
    except (TrainingError, CheckpointError):
        raise
    except (OSError, RuntimeError) as err:
        kept = "the previous checkpoint is unchanged" if Path(path).exists() else "no checkpoint was written"
        raise TrainingError(f"could not write checkpoint {path}: {describe_write_error(err, path)}; {kept} "
                            "(make room or fix the folder, then run the same command again to resume)") from err


# ------------------------------------------------------------------------------ the training state
def load_weights(module: torch.nn.Module, state: dict, what: str, path):
    """``module.load_state_dict(state)``; a mismatch is a :class:`CheckpointError` naming the first one."""
    try:
        module.load_state_dict(state)
    except RuntimeError as err:  # torch lists every mismatch on its own line: the first one, and how many
        lines = [ln.strip() for ln in str(err).splitlines()[1:] if ln.strip()] or [str(err)]
        more = f" (and {len(lines) - 1} more)" if len(lines) > 1 else ""
        raise CheckpointError(f"checkpoint {path}: {what} does not fit this config: {lines[0]}{more}") from err


@dataclass
class TrainState:
    """What a training run saves and restores: one object, one :meth:`save`, one :meth:`resume`.

    It holds the learner (online and target network in ``loss_module``, the exploration module,
    Adam, the target updater), the replay buffer and its n-step window, the env and the collector
    (the drones and the rollout), the counters, the logger's metrics window, and where the run
    writes (``run``: a :class:`~vertinav.training.rundir.RunDir`). The checkpoint file keeps its
    format (``vertinav.policy.FORMAT``, the keys of :meth:`state_dict`).

    TorchRL's collector resets the env and takes the policy's weights when it is built, so a resume
    comes in two steps around building it: :meth:`resume` (the learner, counters, window, buffer)
    before, :meth:`resume_rollout` (drones, carrier, n-step window, then the RNG states) after.
    """

    cfg: Any
    run: Any
    env: Any
    net: torch.nn.Module
    loss_module: torch.nn.Module
    exploration: torch.nn.Module
    optimizer: torch.optim.Optimizer
    target_updater: Any
    buffer: Any
    n_step: Any
    window: dict
    counters: dict = field(default_factory=lambda: dict.fromkeys(COUNTERS, 0))
    collector: Any = None
    remote: bool = False  # collectors in other processes: the drones' state is not saved
    ckpt: dict | None = None
    learn_from: int = -1  # frames collected before the first gradient step

    def __post_init__(self):
        if self.learn_from < 0:
            self.learn_from = int(self.cfg.collector.init_random_frames)

    # ------------------------------------------------------------------------------- resuming
    def resume(self, ckpt: dict | None):
        """The learner's part of ``ckpt`` (``RunDir.open``'s), each value checked before it is loaded;
        ``None``: a fresh run, from ``checkpoint.init_from``'s weights if it names a file."""
        self.ckpt = ckpt
        if ckpt is None:
            if self.cfg.checkpoint.init_from:
                self._init_from(self.cfg.checkpoint.init_from)
            return
        path = self.run.checkpoint
        check_learner_state(ckpt, path, net=self.net, loss_module=self.loss_module, exploration=self.exploration,
                            optimizer=self.optimizer, target_updater=self.target_updater, window=self.window)
        load_weights(self.loss_module, ckpt["loss"], "the loss module (online + target network)", path)
        load_weights(self.exploration, ckpt["exploration"], "the exploration module", path)
        self.optimizer.load_state_dict(ckpt["optimizer"])
        load_plain_state(self.target_updater, ckpt.get("target_updater", {}))
        self.counters.update(ckpt["counters"])
        self.window = ckpt.get("window", self.window)
        if ckpt.get("buffer"):  # only a dump this checkpoint names, checked against its hashes
            load_buffer(self.buffer, self.run.path, ckpt["buffer"])
        else:  # refill the empty buffer (with the current policy) before learning again
            self.learn_from = self.counters["frames"] + int(self.cfg.collector.init_random_frames)

    def _init_from(self, path):
        """Fine-tuning: another run's weights (a training checkpoint's loss module, or a slim policy file's
        online network, the target its copy); everything else starts fresh."""
        src = load_checkpoint(path)
        if "loss" in src:
            load_weights(self.loss_module, src["loss"], "the loss module", path)
        else:
            load_weights(self.net, src["model"], "the network", path)
            with warnings.catch_warnings():  # TorchRL warns that the updater was initialised: copy again, on purpose
                warnings.simplefilter("ignore", UserWarning)
                self.target_updater.init_()
        check_finite(self.loss_module, f"checkpoint {path}")

    def env_seed(self, seed: int) -> int:
        """The train env's seed: a resume without the drones' states re-seeds it from its progress."""
        return seed if self.ckpt is None or self.ckpt.get("env") else seed + self.counters["frames"]

    def resume_rollout(self, collector, policy, device, remote: bool):
        """After the collector is built (and before the loop): the drones, the collector's carrier and
        frame stacks and the n-step window of the checkpoint, then its RNG states (last: building the
        collector and the evaluation model draws from torch's generator)."""
        self.collector, self.remote = collector, remote
        ckpt = self.ckpt
        if ckpt is None:
            return
        if not remote and ckpt.get("env") is not None:
            check_rollout_state(ckpt, self.run.checkpoint, env=self.env, collector=collector, n_step=self.n_step,
                                policy=policy, device=device)
            load_env_state(self.env, ckpt["env"])
            load_collector_state(collector, ckpt["collector"])
            load_multistep_state(self.n_step, ckpt.get("n_step"))
        set_rng_state(ckpt["rng"])

    def describe_resume(self) -> str | None:
        """One line for the user on how this run resumed (``None``: a fresh run)."""
        ckpt = self.ckpt
        if ckpt is None:
            return None
        how = ("exactly" if ckpt.get("env") else "new episodes: the drones of env.num_workers > 1 are not saved") \
            if ckpt.get("buffer") else f"the replay buffer refills until {self.learn_from} frames"
        return (f"resumed from {self.run.checkpoint} at {self.counters['frames']} frames, "
                f"{self.counters['updates']} updates ({how})")

    # --------------------------------------------------------------------------------- saving
    def state_dict(self, buffer_dump: dict | None = None) -> dict:
        """The checkpoint's content: plain tensors and numbers, the learner's on the CPU."""
        from omegaconf import OmegaConf

        remote = self.remote
        return {
            "format": FORMAT,
            "config": OmegaConf.to_yaml(self.cfg, resolve=True),
            "model": to_cpu(self.net.state_dict()),  # learner state on the CPU, whatever device trained it
            "loss": to_cpu(self.loss_module.state_dict()),
            "exploration": to_cpu(self.exploration.state_dict()),
            "optimizer": to_cpu(self.optimizer.state_dict()),
            "target_updater": plain_state(self.target_updater),
            "counters": dict(self.counters),
            "rng": rng_state(),
            "env": None if remote else env_state(self.env),  # None for env.num_workers > 1 or remote collectors
            "collector": None if remote else collector_state(self.collector),
            "n_step": multistep_state(self.n_step),
            "window": self.window,
            "buffer": buffer_dump,
            "maps": self.run.maps,  # the training maps' content hashes: a resume refuses a changed map file
        }

    def save(self, snapshot: bool = False):
        """Write ``run.checkpoint`` atomically (and the buffer dump of ``checkpoint.save_buffer``), after
        checking the weights are finite; a failed write is one :class:`TrainingError`, the previous file kept.
        ``snapshot``: then a slim policy file of it in ``snapshots/`` (:meth:`snapshot`)."""
        frames = self.counters["frames"]
        check_finite(self.loss_module, f"weights at {frames} frames (nothing written)")
        with checkpoint_write(self.run.checkpoint):  # a full disk: one line, the previous checkpoint kept
            dump = dump_buffer(self.buffer, self.run.path, frames) if self.cfg.checkpoint.save_buffer else None
            save_atomic(self.state_dict(dump), self.run.checkpoint)
            prune_dumps(self.run.path, keep=dump and dump["dir"])  # the dumps older checkpoints named
        if snapshot:
            self.snapshot()

    def snapshot(self):
        """A slim policy file of the checkpoint just written, ``snapshots/frames_<frames>.pt``."""
        path = self.run.snapshots / f"frames_{self.counters['frames']:07d}.pt"
        with checkpoint_write(path):
            export_policy(self.run.checkpoint, path)
