"""A training checkpoint's values checked against this run before a resume loads any of them.

A checkpoint's content hash proves the file is the one written, not that its values fit this run:
a resealed file could hold an Adam moment of another shape (the fused kernel then reads past the
tensor), an RNG state of another size, a drone state of another world, a counter that is a string.
:func:`check_learner_state` and :func:`check_rollout_state` compare every value with what will consume
it -- the freshly built modules, optimizer, generators, env and collector of this config -- before
anything is loaded into them; a mismatch is a ``CheckpointError`` naming the key.
"""

from __future__ import annotations

import random

import mujoco
import numpy as np
import torch

from vertinav.training.state import _MJ_STATE, _SCALARS, _td_state, _to_tensors, collector_state, plain_state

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


def check_held_n_step(saved, n_step, held, path):
    """The n-step window of a checkpoint that the local prefetching collector resumes, against the batch in flight
    it kept (``[drones, time]``: its first step is one step of this run's drones as the replay pipeline takes it)."""
    _check_n_step(saved, n_step, held[:, 0] if held.ndim > 1 else held, path)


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
