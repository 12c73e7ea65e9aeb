"""Train a grid of runs as Ray tasks, fly each finished run through the Table I protocol, one table.

The machinery of ``recipes/sweep.py`` (docs/scale-out.md). Ray schedules everything: one task
per training run (``train_task``: the training recipe as a subprocess, in its own ``run_dir``,
which resumes from ``run_dir/checkpoint.pt`` when it exists), one task per (run, map)
evaluation (``evaluate_task``: ``vertinav.eval.protocol.evaluate_job``). Tasks report their
progress through a ``ray.util.queue.Queue``. ``sweep_dir`` must be a folder every node sees
(one machine, or a shared file system on a cluster).

One sweep at a time writes into a ``sweep_dir``: :func:`run_sweep` holds its ``sweep.lock``
(:class:`vertinav.training.lock.FolderLock`) from the start to the table, and each training run
locks its own ``run_dir``. Grid points are keyed by their values as the config resolves them
(``1e-4`` and ``0.0001`` are one value): a value given twice is refused, as are two points whose
composed training configs are equal (``recipes/sweep.py``), so no two runs share a folder.
"""

from __future__ import annotations

import ctypes
import hashlib
import itertools
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from vertinav.checks import override_value
from vertinav.distributed.cluster import ray_init_args
from vertinav.eval.seed_table import bootstrap_ratio_ci, write_trials
from vertinav.training.lock import FolderLock

STOP_GRACE_S = 120  # a stopped sweep waits this long for each training run to write its checkpoint
RECIPE_KEY = "recipe"  # a grid key that picks the training config instead of overriding a key
STOP_FILE = "sweep_stop"  # written into a run folder by a stopped sweep: the run checkpoints and exits
_SAFE = re.compile(r"[^A-Za-z0-9._+-]+")


class SweepError(ValueError):
    """A sweep that cannot run as configured (the message names the key or folder and the rule)."""


# ------------------------------------------------------------------------------------- the plan
@dataclass
class Run:
    name: str                 # <group>_s<seed>: the run's folder and its method name in the tables
    group: str                # the grid point's label (the training config's name without a grid)
    seed: int
    run_dir: str
    overrides: list[str]      # training overrides of this run (the grid point's, then seed, name, run_dir, threads)
    recipe: str = ""          # the training config: the sweep's ``recipe``, or the grid point's
    total_frames: int = 0     # collector.total_frames of the composed config
    frames: int | None = None  # frames of its checkpoint when the sweep starts (None: none)
    grid_point: dict = field(default_factory=dict)


def resolved_value(value):
    """A grid value as the config resolves it: numbers by value (``1e-4`` is ``0.0001``, ``1`` is ``1.0``),
    booleans apart from numbers, lists and mappings by their items; hashable, to key points by."""
    if isinstance(value, bool) or value is None:
        return value
    if isinstance(value, (int, float)):
        return ("number", float(value))
    if isinstance(value, (list, tuple)):
        return ("list", tuple(resolved_value(v) for v in value))
    if isinstance(value, dict):
        return ("mapping", tuple(sorted((str(k), resolved_value(v)) for k, v in value.items())))
    return ("text", str(value))


def grid_points(grid: dict | None) -> list[dict]:
    """Every combination of the grid's values, in the grid's order (``[{}]`` for no grid).

    A value given twice for one key (as resolved: ``[1e-4, 0.0001]``) is a SweepError: its points
    would be one run trained twice into one folder.
    """
    if not grid:
        return [{}]
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SweepError(f"grid.{key}: must be a non-empty list of values, got {values!r}")
        seen = {}
        for v in values:
            first = seen.setdefault(resolved_value(v), v)
            if first is not v:
                raise SweepError(f"grid.{key}: {first!r} and {v!r} are the same value: give each value once "
                                 "(each grid point is one run in its own folder)")
    keys = list(grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]


def group_label(point: dict, default: str) -> str:
    """A folder-safe label of a grid point: the value of a one-key grid of strings, ``key-value_...`` otherwise."""
    if not point:
        label = default
    elif len(point) == 1 and isinstance(next(iter(point.values())), str):
        label = _label(next(iter(point.values())))
    else:
        label = "_".join(f"{k.split('.')[-1]}-{_label(v)}" for k, v in point.items())
    label = _SAFE.sub("-", label).strip("-") or "run"
    return label


def _label(value) -> str:
    if isinstance(value, (list, tuple)):
        return "+".join(_label(v) for v in value) or "none"
    if isinstance(value, dict):
        return "+".join(f"{k}-{_label(v)}" for k, v in value.items()) or "none"
    return str(value)


def plan_runs(seeds, grid, sweep_dir: str | Path, default_group: str, threads: int, recipe: str = "") -> list[Run]:
    """One run per (grid point, seed), named ``<group>_s<seed>`` under ``sweep_dir``.

    A grid key ``recipe`` picks the training config of its points (``{recipe: [d3qn, baseline]}``);
    every other key is an override of the recipe.
    """
    if not seeds:
        raise SweepError("seeds: give at least one seed, e.g. 'seeds=[0,1]'")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise SweepError(f"seeds: {s!r} is not an integer >= 0")
    if len(set(seeds)) != len(seeds):
        raise SweepError(f"seeds={list(seeds)}: a seed is given twice")
    sweep_dir = Path(sweep_dir)
    runs, labels = [], {}
    for point in grid_points(grid):
        group = group_label(point, default_group)
        if group in labels and labels[group] != point:
            raise SweepError(f"grid points {labels[group]} and {point} get the same run name {group!r}")
        labels[group] = point
        for seed in seeds:
            name = f"{group}_s{seed}"
            run_dir = sweep_dir / name
            overrides = [f"{k}={override_value(v)}" for k, v in point.items() if k != RECIPE_KEY]
            overrides += [f"seed={seed}", f"name={name}", f"run_dir={run_dir}", f"threads={int(threads)}"]
            runs.append(Run(name, group, int(seed), str(run_dir), overrides, recipe=str(point.get(RECIPE_KEY, recipe)),
                            grid_point=dict(point)))
    return runs


def check_resumable(run: Run, cfg) -> int | None:
    """Frames of the run's checkpoint (None: it has none), after checking that ``cfg`` may resume it.

    A checkpoint trained with other settings (``vertinav.training.config.training_differences``:
    anything beyond the run's length, logging, checkpointing and threads) is a SweepError naming them.
    """
    import yaml
    from omegaconf import OmegaConf

    from vertinav.policy import CheckpointError, load_checkpoint
    from vertinav.training.checkpoint import changed_maps, map_file, map_hashes
    from vertinav.training.config import training_differences

    path = Path(run.run_dir) / "checkpoint.pt"
    if not path.exists():
        return None
    try:
        ckpt = load_checkpoint(path)
        saved = yaml.safe_load(ckpt.get("config") or "") or {}
    except (CheckpointError, yaml.YAMLError) as err:
        raise SweepError(f"{run.name}: {err}") from None
    diffs = training_differences(saved, OmegaConf.to_container(cfg, resolve=True))
    if diffs:
        raise SweepError(f"{run.name}: {path} was trained with other settings ({'; '.join(diffs)}); "
                         "resuming it would mix them: use another sweep_dir")
    try:
        changed = changed_maps(ckpt.get("maps"), map_hashes(cfg.env.sim), path)
    except CheckpointError as err:
        raise SweepError(f"{run.name}: {err}") from None
    if changed:
        raise SweepError(f"{run.name}: {path} was trained on {', '.join(map_file(m) for m in changed)}, whose "
                         "content has changed since: resuming would mix two worlds: restore the map file or use "
                         "another sweep_dir")
    frames = ckpt.get("counters", {}).get("frames", 0) if isinstance(ckpt.get("counters"), dict) else None
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 0:
        raise SweepError(f"{run.name}: {path}: counters.frames is {frames!r}, not a frame count")
    return frames


def checkpoint_frames(run_dir: str | Path) -> int | None:
    """Frames of the run's checkpoint, or None when it has none (or an unreadable one)."""
    from vertinav.policy import CheckpointError, load_checkpoint

    path = Path(run_dir) / "checkpoint.pt"
    if not path.exists():
        return None
    try:
        frames = load_checkpoint(path).get("counters", {}).get("frames", 0)
    except (CheckpointError, AttributeError):
        return None
    return frames if isinstance(frames, int) and not isinstance(frames, bool) and frames >= 0 else None


# ------------------------------------------------------------------------------------ Ray tasks
def _die_with_parent():
    """The training process gets SIGTERM when the Ray worker that started it dies (Linux: PR_SET_PDEATHSIG).

    No training outlives its task, whatever ended the worker; the recipe answers SIGTERM by
    checkpointing after its batch (unless Ray's own clean-up of the worker's children kills it first).
    """
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
    except (OSError, AttributeError):
        pass


def train_task(run: dict, recipe_cmd: list[str], train_overrides: list[str], events, poll_s: float = 0.5) -> dict:
    """Run (or resume) one training run as a subprocess; report start, checkpoints and the end on ``events``.

    ``recipe_cmd``: the training command before the config name (python, recipes/d3qn.py, [--config-dir D]);
    ``train_overrides``: the sweep's overrides of the recipe, before the run's own.
    Returns ``{"name", "rc", "frames", "seconds", "log"}``.
    """
    import ray

    def report(event: dict):
        # fire and forget: a task blocked in ray.get lends its CPUs to the next task, which would start too early
        events.actor.put_nowait.remote(event)

    run_dir = Path(run["run_dir"])
    run_dir.mkdir(parents=True, exist_ok=True)
    log = run_dir / "train.log"
    start_frames = checkpoint_frames(run_dir) or 0
    node, node_id = ray.util.get_node_ip_address(), ray.get_runtime_context().get_node_id()
    report({"event": "start", "name": run["name"], "frames": start_frames, "node": node, "node_id": node_id})
    cmd = [*recipe_cmd, "--config-name", run["recipe"], *train_overrides, *run["overrides"]]
    ckpt = run_dir / "checkpoint.pt"
    stop_file = run_dir / STOP_FILE
    stop_file.unlink(missing_ok=True)
    stopping = False
    seen = ckpt.stat().st_mtime_ns if ckpt.exists() else None
    t0 = time.perf_counter()
    with log.open("a") as f:
        f.write(f"\n# {' '.join(cmd)}\n")
        f.flush()
        proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, preexec_fn=_die_with_parent,
                                env={**os.environ, "TQDM_MININTERVAL": "5"})
        try:
            while proc.poll() is None:
                time.sleep(poll_s)
                if not stopping and stop_file.exists():  # the sweep was stopped: checkpoint and exit
                    stopping = True
                    proc.send_signal(signal.SIGTERM)
                mtime = ckpt.stat().st_mtime_ns if ckpt.exists() else None
                if mtime is not None and mtime != seen:
                    seen = mtime
                    frames = checkpoint_frames(run_dir)
                    if frames is not None:
                        report({"event": "checkpoint", "name": run["name"], "frames": frames})
        finally:
            if proc.poll() is None:  # the task itself was interrupted: checkpoint, then exit
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=STOP_GRACE_S)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
    stop_file.unlink(missing_ok=True)
    frames = checkpoint_frames(run_dir)
    return {"name": run["name"], "rc": proc.returncode, "frames": frames, "start_frames": start_frames,
            "seconds": time.perf_counter() - t0, "log": str(log), "stopped": stopping, "node": node,
            "node_id": node_id}


def evaluate_task(name: str, checkpoint: str, map_name: str, trials: int, eval_cfg: dict) -> dict:
    """Fly one run on one map through the Table I protocol (``evaluate_job``); its trials as dicts."""
    from vertinav.eval.protocol import evaluate_job
    from vertinav.policy import load_q_network

    info = load_q_network(checkpoint)[1]
    cfg = {**eval_cfg, "methods": {name: checkpoint}}
    _, _, results, _, line = evaluate_job((map_name, name, trials, cfg, info["image"], info["frames"],
                                           info["camera"]))
    return {"name": name, "map": map_name, "results": results, "line": line}


def ray_imap_unordered(fn, items, num_cpus: float = 1, ray_init: dict | None = None):
    """``fn(item)`` for every item as Ray tasks; yields each result as its task ends.

    Starts Ray with ``ray_init`` unless it runs; without ``ray_init``: the cluster of ``RAY_ADDRESS``, or a new
    local Ray (``vertinav.distributed.cluster.ray_init_args``), never a ``ray start`` cluster it was not given.
    """
    import ray

    if not ray.is_initialized():
        ray.init(**(ray_init or ray_init_args(None)))
    task = ray.remote(num_cpus=num_cpus)(fn)
    pending = [task.remote(item) for item in items]
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        yield ray.get(ready[0])


def _last_error(log: str) -> str:
    try:
        errors = [ln for ln in Path(log).read_text(errors="replace").splitlines() if ln.startswith("error:")]
    except OSError:
        return ""
    return f" ({errors[-1]})" if errors else ""


# ---------------------------------------------------------------------------------- the tables
def eval_settings(eval_cfg: dict, maps: list[tuple[str, int]]) -> dict:
    """The protocol settings an evaluation's trials depend on (a cached evaluation is reused only if equal)."""
    keys = ("seed", "flight_time_cap", "start_noise", "epsilon", "depth_noise", "disturbance")
    return {"maps": [list(m) for m in maps], **{k: eval_cfg.get(k) for k in keys}}


def settings_key(settings: dict) -> str:
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:16]


def sweep_table(runs: list[Run], trials: dict, metric: str, pair: list[str] | None, samples: int,
                boot_seed: int) -> dict:
    """Per-run means, seed means per group and the ratio of seed means of ``pair`` (A, B) per map.

    ``trials``: ``{(run name, map): [trial dicts]}`` of the evaluated runs.
    """
    maps = list(dict.fromkeys(m for (_, m) in trials))
    groups = list(dict.fromkeys(r.group for r in runs))
    per_run, per_group, ratio = [], [], []
    for m in maps:
        by_group: dict[str, dict[int, float]] = {g: {} for g in groups}
        for r in runs:
            res = trials.get((r.name, m))
            if not res:
                continue
            v = float(np.mean([t[metric] for t in res]))
            by_group[r.group][r.seed] = v
            per_run.append({"map": m, "run": r.name, "group": r.group, "seed": r.seed, "trials": len(res),
                            **{k: float(np.mean([t[k] for t in res])) for k in dict.fromkeys(
                                ["travel_distance", "flight_time", metric])},
                            "collisions": sum(t["end"] == "collision" for t in res)})
        for g in groups:
            v = np.array([by_group[g][s] for s in sorted(by_group[g])])
            if len(v):
                per_group.append({"map": m, "group": g, "seeds": sorted(by_group[g]), "mean": float(v.mean()),
                                  "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0})
        if pair:
            a, b = by_group.get(pair[0], {}), by_group.get(pair[1], {})
            common = sorted(set(a) & set(b))
            if common:
                va, vb = np.array([a[s] for s in common]), np.array([b[s] for s in common])
                lo, hi = bootstrap_ratio_ci(va, vb, samples, boot_seed)
                ratio.append({"map": m, "a": pair[0], "b": pair[1], "seeds": common,
                              "ratio": float(va.mean() / vb.mean()) if vb.mean() else math.inf,
                              "ci95": [lo, hi], "a_wins": int((va > vb).sum())})
    return {"metric": metric, "pair": pair, "bootstrap": {"samples": int(samples), "seed": int(boot_seed)},
            "per_run": per_run, "per_group": per_group, "ratio": ratio}


def render_table(table: dict) -> str:
    metric = table["metric"]
    cols = list(dict.fromkeys(["travel_distance", "flight_time", metric]))
    lines = [f"| map | run | seed | trials | {' | '.join(cols)} | collisions |",
             "|---|---|---|---|" + "---|" * len(cols) + "---|"]
    lines += [f"| {r['map']} | {r['run']} | {r['seed']} | {r['trials']} | "
              + " | ".join(f"{r[c]:.2f}" for c in cols) + f" | {r['collisions']}/{r['trials']} |"
              for r in table["per_run"]]
    lines += ["", f"| map | group | seeds | {metric}: mean of seed means | std over seeds |", "|---|---|---|---|---|"]
    lines += [f"| {g['map']} | {g['group']} | {len(g['seeds'])} | {g['mean']:.2f} | {g['std']:.2f} |"
              for g in table["per_group"]]
    if table["ratio"]:
        b = table["bootstrap"]
        lines += ["", f"| map | {table['pair'][0]} / {table['pair'][1]}: ratio of seed means | 95 % seed-bootstrap "
                  f"interval ({b['samples']} resamples, seed {b['seed']}) | seeds where {table['pair'][0]} is higher |",
                  "|---|---|---|---|"]
        lines += [f"| {r['map']} | {r['ratio']:.2f} | {r['ci95'][0]:.2f}-{r['ci95'][1]:.2f} | "
                  f"{r['a_wins']}/{len(r['seeds'])} |" for r in table["ratio"]]
    return "\n".join(lines) + "\n"


def write_outputs(sweep_dir: Path, table: dict, trials: dict, plan: dict, name: str = "sweep"):
    """``<name>.md``, ``<name>.json`` and ``<name>_trials.csv`` (``trials.csv`` for the name ``sweep``)."""
    (sweep_dir / f"{name}.json").write_text(json.dumps({**table, "plan": plan}, indent=1, default=str))
    (sweep_dir / f"{name}.md").write_text(render_table(table))
    rows = [{"map": m, "method": run, "trial": i, **t} for (run, m), res in trials.items() for i, t in enumerate(res)]
    if rows:
        write_trials(sweep_dir / ("trials.csv" if name == "sweep" else f"{name}_trials.csv"), rows)


# ---------------------------------------------------------------------------------- the driver
@dataclass
class SweepSettings:
    recipe_cmd: list[str]         # python recipes/d3qn.py [--config-dir D] (each run adds --config-name)
    train_overrides: list[str]    # the command line's training overrides (before each run's own)
    sweep_dir: str
    num_cpus: float = 1
    num_gpus: float = 0
    eval_num_cpus: float = 1
    eval_cfg: dict = field(default_factory=dict)
    eval_maps: list = field(default_factory=list)   # [(map, trials)]
    metric: str = "travel_distance"
    pair: list | None = None
    bootstrap_samples: int = 10000
    bootstrap_seed: int = 0
    ray_init: dict = field(default_factory=ray_init_args)  # ray.init's arguments (cluster.ray_init_args)
    table_name: str = "sweep"     # the outputs' file names in sweep_dir


def run_sweep(runs: list[Run], s: SweepSettings, write=print) -> tuple[int, dict]:
    """Train, resume or skip every run, evaluate each finished one, write the table; (runs done, table).

    Ctrl-C stops it: every training run writes a checkpoint and exits; (runs done, None). ``sweep_dir`` is
    locked meanwhile: a second sweep into it is refused (:class:`~vertinav.training.lock.FolderBusy`).
    """
    sweep_dir = Path(s.sweep_dir)
    names, folders = [r.name for r in runs], [r.run_dir for r in runs]
    twice = sorted({r.name for r in runs if names.count(r.name) > 1 or folders.count(r.run_dir) > 1})
    if twice:
        raise SweepError(f"runs {', '.join(twice)} are planned twice: each run needs a folder of its own")
    with FolderLock(sweep_dir, "sweep", "sweep_dir"):  # one sweep per sweep_dir; refused at once otherwise
        return _run_sweep(runs, s, write)


def _run_sweep(runs: list[Run], s: SweepSettings, write) -> tuple[int, dict]:
    import ray
    import tqdm
    from ray.util.queue import Empty, Queue

    sweep_dir = Path(s.sweep_dir)
    ctx: dict = {}  # Ray starts only when there is a task to run

    def ray_ctx() -> dict:
        if not ctx:
            if not ray.is_initialized():
                ray.init(**s.ray_init)
            ctx["events"] = Queue(actor_options={"num_cpus": 0})
            ctx["train"] = ray.remote(train_task).options(num_cpus=s.num_cpus, num_gpus=s.num_gpus, max_retries=0)
            ctx["evaluate"] = ray.remote(evaluate_task).options(num_cpus=s.eval_num_cpus, max_retries=0)
        return ctx
    settings = eval_settings(s.eval_cfg, s.eval_maps)
    key = settings_key(settings)
    by_name = {r.name: r for r in runs}
    trials: dict[tuple[str, str], list] = {}
    pending: dict = {}   # ref -> ("train", name) | ("eval", name, map)
    left_maps: dict[str, set] = {}
    done, failed = 0, []
    nodes: dict[str, dict] = {}  # run name -> the Ray node it trained on: {"ip", "id"}
    bar = tqdm.tqdm(total=len(runs), desc="sweep", unit="run", dynamic_ncols=True)

    def say(line: str):
        if write is print:
            bar.write(line)
            sys.stdout.flush()  # one line per event, also into a pipe or a log file
        else:
            write(line)

    def start_evaluation(run: Run, frames: int):
        cache = Path(run.run_dir) / f"evaluation_{key}.json"
        if cache.exists():
            stored = json.loads(cache.read_text())
            if stored.get("checkpoint_frames") == frames and stored.get("settings") == json.loads(
                    json.dumps(settings, default=str)):
                for m, res in stored["trials"].items():
                    trials[(run.name, m)] = res
                finish(run, "evaluation reused")
                return
        left_maps[run.name] = {m for m, _ in s.eval_maps}
        ckpt = str(Path(run.run_dir) / "checkpoint.pt")
        for m, n in s.eval_maps:
            pending[ray_ctx()["evaluate"].remote(run.name, ckpt, m, int(n), s.eval_cfg)] = ("eval", run.name, m)

    def finish(run: Run, how: str):
        nonlocal done
        done += 1
        bar.update(1)
        means = ", ".join(f"{m} {np.mean([t[s.metric] for t in trials[(run.name, m)]]):.2f}"
                          for m, _ in s.eval_maps)
        say(f"[done] {run.name}: {how}; {s.metric} {means}")

    for run in runs:
        frames = run.frames
        if frames is not None and frames >= run.total_frames:
            say(f"[trained] {run.name}: complete at {frames} frames (not trained again)")
            start_evaluation(run, frames)
            continue
        c = ray_ctx()
        pending[c["train"].remote(asdict(run), s.recipe_cmd, s.train_overrides, c["events"])] = ("train", run.name)

    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
            try:
                for e in ctx["events"].get_nowait_batch(ctx["events"].qsize()):
                    if e["event"] == "start":
                        how = f"resumes from {e['frames']} frames" if e["frames"] else "starts"
                        say(f"[start] {e['name']}: {how} on {e['node']} (node {e['node_id'][:12]})")
                    else:
                        say(f"[checkpoint] {e['name']}: {e['frames']}/{by_name[e['name']].total_frames} frames")
            except Empty:
                pass
            for ref in ready:
                what = pending.pop(ref)
                run = by_name[what[1]]
                try:
                    out = ray.get(ref)
                except ray.exceptions.RayError as err:
                    failed.append(run.name)
                    say(f"[failed] {run.name}: {what[0]} task: {str(err).splitlines()[0]}")
                    continue
                if what[0] == "train":
                    nodes[run.name] = {"ip": out["node"], "id": out["node_id"]}
                    if out["rc"] != 0 or out["frames"] is None or out["frames"] < run.total_frames:
                        failed.append(run.name)
                        say(f"[failed] {run.name}: training exited {out['rc']} at {out['frames']} frames"
                            f"{_last_error(out['log'])}; see {out['log']}")
                        continue
                    say(f"[trained] {run.name}: {out['start_frames']} -> {out['frames']} frames "
                        f"in {out['seconds']:.0f} s")
                    start_evaluation(run, out["frames"])
                else:
                    trials[(run.name, out["map"])] = out["results"]
                    say(f"[evaluated] {out['line'].strip()}")
                    left_maps[run.name].discard(out["map"])
                    if not left_maps[run.name]:
                        cache = Path(run.run_dir) / f"evaluation_{key}.json"
                        cache.write_text(json.dumps({"settings": settings, "checkpoint_frames": checkpoint_frames(
                            run.run_dir), "trials": {m: trials[(run.name, m)] for m, _ in s.eval_maps}}, default=str))
                        finish(run, "evaluated")
    except KeyboardInterrupt:  # Ctrl-C: every training run writes its checkpoint and stops; nothing new starts
        trains = {ref: by_name[what[1]] for ref, what in pending.items() if what[0] == "train"}
        queued = [ref for ref, run in trains.items() if not Path(run.run_dir).is_dir()]  # a task makes it first
        for ref in queued:  # never starts
            ray.cancel(ref)
            del trains[ref]
        say(f"[stop] interrupted: {len(trains)} training runs write their checkpoints and stop, {len(queued)} queued "
            "ones do not start (Ctrl-C again: stop at once); start the sweep again to resume them")
        for run in trains.values():
            (Path(run.run_dir) / STOP_FILE).touch()
        ready, _ = ray.wait(list(trains), num_returns=len(trains), timeout=STOP_GRACE_S + 10) if trains else ([], [])
        for ref in ready:
            try:
                out = ray.get(ref)
                say(f"[stopped] {out['name']}: " + (f"checkpoint at {out['frames']} frames" if out["frames"]
                                                     else "no checkpoint yet"))
            except ray.exceptions.RayError:
                pass
        bar.close()
        return done, None
    bar.close()
    evaluated = {k: v for k, v in trials.items() if k[0] not in failed}
    table = sweep_table(runs, evaluated, s.metric, s.pair, s.bootstrap_samples, s.bootstrap_seed)
    plan = {"recipe_cmd": s.recipe_cmd, "train_overrides": s.train_overrides,
            "runs": [asdict(r) for r in runs], "evaluation": settings, "failed": failed, "nodes": nodes}
    write_outputs(sweep_dir, table, evaluated, plan, s.table_name)
    return done, table
