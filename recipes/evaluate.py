"""Reproduce Table I (paper §V-B): TD and T of random / baseline / proposed on maps A, B, C.

    python recipes/evaluate.py [--quick] [--trials N] [--maps map_a,path/to/map.yaml] [--no-generalisation]
                               [--config-name NAME | --config F] [Hydra overrides: key=value, +key=value ...]

The settings are ``recipes/config/evaluate.yaml``, composed by Hydra: overrides use the
training recipe's syntax (``out_dir=runs/eval/mine``, ``methods.baseline=null``,
``+methods.proposed_s1=runs/s1/checkpoint.pt``). ``--trials`` and ``--maps`` are short
forms (``--trials`` sets the generalisation maps' trials too); ``--quick`` flies 2 trials per
map and method to a 60 s cap and records no video (it prints what it cuts).
Outputs go to ``out_dir``: ``runs/eval/<date_time>/`` by default (git-ignored); ``trials.csv``
grows as each job ends. The committed tables in ``docs/results/`` are rewritten only by the
named configs that own them, as they stand: ``python recipes/evaluate.py --config-name table1`` (the
committed pair) and ``--config-name table1_seeds`` (the seed-level table from the committed seeds'
checkpoints); those take only ``jobs``, ``threads``, ``backend`` and ``record.*`` overrides. Any other
output folder inside ``docs/`` (``out_dir``, ``seed_table.out_dir``, ``record.dir``) is refused before
anything flies.

Every method flies the env its policy file's config describes (control rate, physics step, dynamics,
actions, camera, frame stack, image pipeline and depth range: ``vertinav.eval.protocol.policy_flight``);
agents trained in different envs are refused, naming the keys, and the random policy flies the agents' env.

Every method flies the same trials: trial i starts from the map's start pose
``i mod n`` with a seeded perturbation (``start_noise``). Policies see the
6-frame depth stack only; the Lidars feed no policy. A trial ends at the first
real contact or at the flight-time cap. The 35 trials of one map fly side by
side in one batched ``DroneNavEnv`` so the network runs once per step for all.
Outputs (``out_dir``): table1.md, table1.json, trials.csv, pictures.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch
import tqdm
from scipy import stats

from vertinav.envs.config import ConfigError, check_number
from vertinav.envs.disturbance import AirDisturbance
from vertinav.envs.maps import MapError, load_map
from vertinav.envs.factory import DEFAULT_PIPELINE
from vertinav.eval.protocol import evaluate_job, flight_differences, policy_flight
from vertinav.eval.protocol import trial_env  # noqa: F401  (trial_env: for tests and users)
from vertinav.eval.seed_table import check_rows, split_method, write_trials
from vertinav.eval.report import (COMMITTED_CONFIGS, NEUTRAL_KEYS, check_outputs, method_colors,  # noqa: F401
                                  picture_name, plot_results, write_outputs, write_seed_tables)
from vertinav.eval.splits import check_role
from vertinav.policy import CheckpointError, load_q_network

CONFIG_DIR = Path(__file__).resolve().parent / "config"
CONFIG = CONFIG_DIR / "evaluate.yaml"
DOCS = CONFIG_DIR.parent.parent / "docs"  # committed documentation and results (tracked in git)
QUICK = {"trials": 2, "generalisation.trials": 2, "flight_time_cap": 60.0, "record.trials": 0}  # what --quick flies


def load_config(path, overrides) -> dict:
    """The evaluation config at ``path`` composed by Hydra with ``overrides``, as a plain dict.

    Hydra's struct mode names an unknown key (``+key=value`` adds one, e.g. a method).
    """
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    path = Path(path).resolve()
    if not path.is_file():
        raise SystemExit(f"evaluation config {path} does not exist")
    try:
        with initialize_config_dir(str(path.parent), version_base="1.3"):
            cfg = compose(path.stem, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as err:
        raise SystemExit(f"evaluation config: {err}") from None
    return OmegaConf.to_container(cfg, resolve=True)


def check_config(cfg: dict):
    """The evaluation settings' types and ranges, before anything flies (``SystemExit`` naming the key)."""
    try:
        check_number("trials", cfg["trials"], low=1, high=100_000, integer=True)
        check_number("flight_time_cap", cfg["flight_time_cap"], low=0.0, high=1e6, low_open=True, unit="s")
        check_number("seed", cfg["seed"], low=0, high=2**32 - 1, integer=True)
        check_number("epsilon", cfg.get("epsilon") or 0.0, low=0.0, high=1.0)
        check_number("threads", cfg["threads"], low=1, high=256, integer=True)
        check_number("jobs", cfg["jobs"], low=1, high=256, integer=True)
        rec = cfg.get("record") or {}
        check_number("record.trials", rec.get("trials", 0), low=0, high=100_000, integer=True)
        if rec.get("trials", 0) and not (isinstance(rec.get("dir"), str) and rec["dir"].strip()):
            raise ConfigError(f"record.dir={rec.get('dir')!r}: record.trials={rec['trials']} needs the folder the "
                              "recordings go to (a non-empty path)")
        gen = cfg.get("generalisation")
        if gen:
            check_number("generalisation.trials", gen["trials"], low=1, high=100_000, integer=True)
            if not isinstance(gen["seeds"], list):
                raise ConfigError(f"generalisation.seeds must be a list of seeds, got {gen['seeds']!r:.60}")
    except ConfigError as err:
        raise SystemExit(f"evaluation config: {err}") from None
    if not isinstance(cfg["maps"], list) or not cfg["maps"] or not all(isinstance(m, str) and m for m in cfg["maps"]):
        raise SystemExit(f"evaluation config: maps must be a non-empty list of map names, got {cfg['maps']!r:.80}")
    if not isinstance(cfg["methods"], dict) or not cfg["methods"]:
        raise SystemExit("evaluation config: methods must name at least one method (name: checkpoint or null)")
    st = cfg.get("seed_table")
    if st is not None:
        shape = ("evaluation config: seed_table must be null or {name: NAME, groups: {baseline: GROUP, proposed: "
                 "GROUP[, ROW: GROUP ...]}, out_dir: DIR}")
        if not isinstance(st, dict) or not st or set(st) - {"name", "groups", "out_dir"}:
            raise SystemExit(f"{shape}, got {st!r:.80}")
        for key in ("name", "out_dir"):
            if st.get(key) is not None and (not isinstance(st[key], str) or not st[key].strip()):
                raise SystemExit(f"{shape}: {key} must be null or a non-empty string, got {st[key]!r:.40}")
        groups = st.get("groups") or {"baseline": "baseline", "proposed": "proposed"}
        try:
            check_rows(groups)
        except ValueError as err:
            raise SystemExit(f"{shape}: {err}") from None
        seeded = {split_method(str(m))[0] for m in cfg["methods"] if split_method(str(m))[1] is not None}
        for row, group in groups.items():
            if group not in seeded:  # found now, not after the flights
                raise SystemExit(f"evaluation config: seed_table row {row}: no method is named {group}_s<seed>")
    gen = cfg.get("generalisation") or {}
    flown = [*cfg["maps"], *(f"procedural:{g}" for g in gen.get("seeds", []))]
    try:  # choices are made on validation maps: no test map, no training maze, no generalisation map
        check_role(cfg.get("role", "test"), flown)
    except ValueError as err:
        raise SystemExit(f"evaluation config (role: {cfg.get('role', 'test')!s:.20}): {err}") from None


def agents_flight(infos: dict) -> dict:
    """The env every method flies (``vertinav.eval.protocol.policy_flight``): the one the agents' policy files
    describe (control rate, physics step, dynamics, actions, camera, frames, image and depth range).

    ``infos``: method -> ``load_q_network``'s info. Agents trained in different envs are refused, naming the
    config keys that differ; with no agent (the random policy alone) the defaults fly.
    """
    if not infos:
        return policy_flight({"config": {}, "frames": 6, "image": dict(DEFAULT_PIPELINE["image"])})
    (first, info0), *others = infos.items()
    flight = policy_flight(info0)
    for method, info in others:
        differ = flight_differences(flight, policy_flight(info))
        if differ:
            raise SystemExit(f"the agents were trained with different observation pipelines or envs ({first} and "
                             f"{method} differ in {', '.join(differ)}); evaluate them separately")
    return flight


def _worker_pool(n: int):
    """``n`` spawned worker processes that ignore SIGINT from their first instruction on.

    SIGINT is ignored in this process while they start (an ignored signal stays ignored across ``exec``, and
    Python then installs no handler of its own), so a Ctrl-C while they import prints no traceback of theirs;
    the parent's handler is back before the first job.
    """
    import signal
    import threading

    from vertinav.eval.protocol import ignore_interrupts

    ctx = multiprocessing.get_context("spawn")
    if threading.current_thread() is not threading.main_thread():
        return ctx.Pool(n, initializer=ignore_interrupts)
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return ctx.Pool(n, initializer=ignore_interrupts)
    finally:
        signal.signal(signal.SIGINT, previous)


def summarise(values) -> dict:
    v = np.asarray(values, float)
    n = len(v)
    sd = float(v.std(ddof=1)) if n > 1 else 0.0
    half = float(stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n)) if n > 1 else 0.0
    return {"mean": float(v.mean()), "std": sd, "ci95": [float(v.mean()) - half, float(v.mean()) + half]}


def main(argv=None):
    from vertinav.eval.config import SCHEMAS, check_overrides, help_text
    from vertinav.eval.config import ConfigError as KeyError_

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=help_text("evaluate", hydra=False))  # every key, its type and rule
    ap.add_argument("--config", default=None, help="an evaluation config file (default: recipes/config/evaluate.yaml)")
    ap.add_argument("--config-name", default=None, help="an evaluation config in recipes/config, e.g. table1")
    ap.add_argument("--quick", action="store_true", help="2 trials per map and method, 60 s cap, no recordings")
    ap.add_argument("--trials", type=int, default=None, help="trials per map and method (quick looks)")
    ap.add_argument("--maps", default=None, help="comma-separated maps (default: the config's)")
    ap.add_argument("--no-generalisation", action="store_true")
    args, overrides = ap.parse_known_args(argv)
    if args.config and args.config_name:
        raise SystemExit("give --config or --config-name, not both")
    config = Path(args.config) if args.config else CONFIG_DIR / f"{args.config_name or 'evaluate'}.yaml"
    if args.config_name and not config.is_file():
        known = sorted(p.stem for p in CONFIG_DIR.glob("*.yaml") if p.stem == "evaluate" or
                       "- evaluate\n" in p.read_text() or "\nrole: " in p.read_text())
        raise SystemExit(f"no evaluation config {args.config_name!r} in {CONFIG_DIR}; known: {known}")
    if config.resolve().parent == CONFIG_DIR.resolve():  # a named config: its keys are the schema's
        try:  # a mistyped key gets "did you mean"
            check_overrides(SCHEMAS["evaluate"][0], overrides, "evaluate", types=False)  # check_config: values
        except KeyError_ as err:
            raise SystemExit(f"evaluation config: {err}") from None
    short = {}  # the short forms go first: an explicit override (generalisation.trials=2) still wins
    if args.quick:
        short.update(QUICK)
        print("quick look: " + ", ".join(f"{k}={v}" for k, v in QUICK.items()) + " (the protocol: 35 trials, "
              "1000 s)", flush=True)
    if args.trials is not None:
        if args.trials < 1:
            raise SystemExit(f"--trials must be >= 1, got {args.trials}")
        short.update({"trials": args.trials, "generalisation.trials": args.trials})
    if short and not load_config(config, overrides).get("generalisation"):  # e.g. the validation protocol
        short = {k: v for k, v in short.items() if not k.startswith("generalisation.")}
    cfg = load_config(config, [f"{k}={v}" for k, v in short.items()] + overrides)
    if args.maps is not None:
        cfg["maps"] = [m.strip() for m in args.maps.split(",")]
        if not all(cfg["maps"]):
            raise SystemExit(f"--maps: give comma-separated map names, e.g. --maps map_a,map_b; got {args.maps!r:.80}")
    check_config(cfg)
    # committed results: refused
    check_outputs(cfg, config, load_config(config, []), args.no_generalisation, CONFIG_DIR, DOCS)
    torch.set_num_threads(int(cfg["threads"]))
    out = Path(cfg["out_dir"])
    out.mkdir(parents=True, exist_ok=True)
    for m in cfg["maps"]:
        load_map(m)  # unknown map -> MapError listing the known ones, before any flying
    try:
        AirDisturbance.from_config(cfg.get("disturbance"))  # a malformed disturbance fails before any flying
    except ValueError as err:
        raise SystemExit(str(err)) from None

    agents = {}
    for method, path in cfg["methods"].items():
        agents[method] = None if path is None else load_q_network(path)  # fails early on a bad checkpoint
    flight = agents_flight({m: a[1] for m, a in agents.items() if a is not None})
    frames, image, camera, sim = flight["frames"], flight["image"], flight["sim"]["camera"], flight["sim"]

    all_rows, summary, paths_by_map = [], {}, {}
    t_start = time.perf_counter()
    eval_maps = [(m, cfg["trials"]) for m in cfg["maps"]]
    if not args.no_generalisation and cfg.get("generalisation"):
        eval_maps += [(f"procedural:{s}", cfg["generalisation"]["trials"]) for s in cfg["generalisation"]["seeds"]]
    # one job per (map, method); agents first, since they fly longest
    jobs = [(m, method, trials, cfg, image, frames, camera, sim) for m, trials in eval_maps for method in agents]
    jobs.sort(key=lambda j: cfg["methods"][j[1]] is None)
    n_jobs = max(1, min(int(cfg["jobs"]), len(jobs)))
    backend = cfg.get("backend", "local")
    if backend not in ("local", "ray"):
        raise SystemExit(f"evaluation config: backend must be 'local' or 'ray', got {backend!r}")
    if backend == "ray":  # every job a Ray task (one CPU each): a local Ray, or the cluster of RAY_ADDRESS
        from vertinav.distributed.sweep import ray_imap_unordered

        done, n_jobs = ray_imap_unordered(evaluate_job, jobs), 1  # n_jobs = 1: no process pool to close
    elif n_jobs == 1:
        done = map(evaluate_job, jobs)
    else:  # separate processes (spawned: no forked torch / MuJoCo state), each on one thread; Ctrl-C is the
        # parent's to handle (it ends the pool), so the workers ignore it
        pool = _worker_pool(n_jobs)
        done = pool.imap_unordered(evaluate_job, jobs)
    results_by_job = {}
    bar = tqdm.tqdm(total=len(jobs), desc="evaluation", unit="job", dynamic_ncols=True)
    partial = out / "trials.csv"
    try:
        for map_name, method, results, paths, line in done:
            results_by_job[(map_name, method)] = (results, paths)
            bar.write(line)
            bar.update(1)
            # each finished job's trials at once, so a stopped evaluation keeps what it flew
            write_trials(partial, [{"map": map_name, "method": method, "trial": i, **r}
                                   for i, r in enumerate(results)], append=bar.n > 1)
    except BaseException:  # Ctrl-C or a failed job: stop the workers now, keep the rows written so far
        bar.close()
        if n_jobs > 1:
            pool.terminate()
            pool.join()
        if results_by_job:
            print(f"the trials of the {len(results_by_job)} finished job(s) are in {partial}", file=sys.stderr)
        raise
    bar.close()
    if n_jobs > 1:
        pool.close()
        pool.join()
    for map_name, trials in eval_maps:
        summary[map_name], paths_by_map[map_name] = {}, {}
        for method in agents:
            results, paths = results_by_job[(map_name, method)]
            for i, r in enumerate(results):
                all_rows.append({"map": map_name, "method": method, "trial": i, **r})
            td = summarise([r["travel_distance"] for r in results])
            tt = summarise([r["flight_time"] for r in results])
            summary[map_name][method] = {"td_mean": td["mean"], "td_std": td["std"], "td_ci95": td["ci95"],
                                         "t_mean": tt["mean"], "t_std": tt["std"], "t_ci95": tt["ci95"],
                                         "trials": trials,
                                         "collisions": sum(r["end"] == "collision" for r in results),
                                         "net_progress_mean": float(np.mean([abs(r["net_progress"])
                                                                             for r in results])),
                                         "bars_crossed_mean": float(np.mean([r["bars_crossed"] for r in results]))}
            paths_by_map[map_name][method] = paths
        if "proposed" in agents and "baseline" in agents:
            a = [r["travel_distance"] for r in all_rows if r["map"] == map_name and r["method"] == "proposed"]
            b = [r["travel_distance"] for r in all_rows if r["map"] == map_name and r["method"] == "baseline"]
            varied = np.std(a) + np.std(b) > 0  # the tests are undefined for two constant samples
            summary[map_name]["proposed_vs_baseline"] = {
                "welch_t_p": float(stats.ttest_ind(a, b, equal_var=False).pvalue) if varied else math.nan,
                "mann_whitney_p": float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)
                if varied else math.nan,
                "td_ratio": float(np.mean(a) / np.mean(b)) if np.mean(b) > 0 else math.inf,
            }
    elapsed = time.perf_counter() - t_start
    write_outputs(out, cfg, summary, all_rows, paths_by_map, elapsed)
    write_seed_tables(out, cfg, all_rows)
    print(f"evaluation took {elapsed:.0f} s; results in {out}/")
    return summary


def run(argv=None) -> int:
    """The command line: :func:`main`, its errors as one line and a non-zero exit status.

    Bad input (a config, map or checkpoint error) ends with ``evaluate: <message>`` and status 1
    (``HYDRA_FULL_ERROR=1``: the traceback); an ``OSError`` with ``error: <what>: <path>`` and status 2;
    Ctrl-C with ``evaluate: interrupted`` and status 130 (``vertinav.cli.one_line_errors``).
    """
    from vertinav.cli import one_line_errors

    with one_line_errors("evaluate"):
        try:
            return 0 if main(argv) is not None else 1
        except (MapError, ConfigError, CheckpointError) as err:  # bad input: one line
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            sys.exit(f"evaluate: {err}")


if __name__ == "__main__":
    sys.exit(run())
