"""Reproduce Table I (paper §V-B): TD and T of random / baseline / proposed on maps A, B, C.

    python recipes/evaluate.py [--config-name NAME] [KEY=VALUE ...]
    python recipes/evaluate.py quick=true 'maps=[map_a]' generalisation=null      # a quick look
    python recipes/evaluate.py --config-name validation '+methods.mine=runs/d3qn_proposed/checkpoint.pt'
    python recipes/evaluate.py --help                                           # every key, its type and rule

``@hydra.main`` over ``recipes/config/evaluate.yaml`` (``--config-name``: validation, table1, table1_seeds, or
a config of ``--config-dir DIR``), typed by ``EvalConfig`` (``vertinav/eval/config.py``): a mistyped key gets
"did you mean", a value of the wrong type or out of its range names the key and its rule, before anything
flies. Overrides use Hydra's syntax (``out_dir=runs/eval/mine``, ``methods.baseline=null``,
``+methods.proposed_s1=runs/s1/checkpoint.pt``, ``'~methods' '+methods={a: a.pt}'``). ``quick=true`` flies
2 trials per map and method to a 60 s cap and records nothing, where the command line does not set those
keys (it prints what it cuts); ``trials`` is the maps' trials, ``generalisation.trials`` the generalisation
maps', ``generalisation=null`` flies none.
Outputs go to ``out_dir``: ``runs/eval/<date_time>/`` by default (git-ignored); ``trials.csv``
grows as each job ends. The committed tables in ``docs/results/`` are rewritten only by the
named configs that own them, as they stand: ``python recipes/evaluate.py --config-name table1`` (the
committed pair) and ``--config-name table1_seeds`` (the tuned seed-level Table I from the final agents'
checkpoints); those take only ``jobs``, ``threads``, ``backend`` and ``record.*`` overrides. Any other
output folder inside ``docs/`` (``out_dir``, ``seed_table.out_dir``, ``record.dir``) is refused before
anything flies.

Every method flies the env its policy file's config describes (control rate, physics step, dynamics,
actions, camera, frame stack, image pipeline and depth range: ``vertinav.eval.protocol.policy_flight``):
agents of different observation pipelines each see their own; agents of different simulator settings
(``env.sim``) are refused, naming the keys, and the random policy flies the agents' simulator.

Every method flies the same trials: trial i starts from the map's start pose
``i mod n`` with a seeded perturbation (``start_noise``). Policies see the
6-frame depth stack only; the Lidars feed no policy. A trial ends at the first
real contact or at the flight-time cap. The trials of one map fly side by
side in one batched ``DroneNavEnv`` so the network runs once per step for all.
Outputs (``out_dir``): table1.md, table1.json, summary.json, trials.csv, pictures
(``vertinav/eval/report.py``).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import sys
import time
from pathlib import Path

import hydra
import torch
import tqdm

from vertinav.envs.config import ConfigError
from vertinav.envs.disturbance import AirDisturbance
from vertinav.envs.maps import MapError, load_map
from vertinav.envs.factory import DEFAULT_PIPELINE
from vertinav.eval.config import EvalConfig, call_hydra, check_overrides, check_values, keep_outcome
from vertinav.eval.protocol import evaluate_job, flight_differences, policy_flight
from vertinav.eval.protocol import trial_env  # noqa: F401  (trial_env: for tests and users)
from vertinav.eval.seed_table import check_rows, split_method, write_trials
from vertinav.eval.report import (COMMITTED_CONFIGS, NEUTRAL_KEYS, check_outputs, method_colors,  # noqa: F401
                                  picture_name, plot_results, summarise, summary_table, write_outputs,
                                  write_seed_tables)
from vertinav.eval.splits import check_role
from vertinav.policy import CheckpointError, load_q_network

CONFIG_DIR = Path(__file__).resolve().parent / "config"  # absolute: the recipe also runs loaded as a file
CONFIG = CONFIG_DIR / "evaluate.yaml"
DOCS = CONFIG_DIR.parent.parent / "docs"  # committed documentation and results (tracked in git)
QUICK = {"trials": 2, "generalisation.trials": 2, "flight_time_cap": 60.0, "record.trials": 0}  # what quick=true flies


def load_config(path, overrides) -> dict:
    """The evaluation config at ``path`` composed by Hydra with ``overrides``, as a plain dict (the recipe's
    own composition, without running it). A config outside recipes/config finds recipes/config's too.

    Hydra's struct mode names an unknown key (``+key=value`` adds one, e.g. a method): ``SystemExit``.
    """
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    path = Path(path).resolve()
    if not path.is_file():
        raise SystemExit(f"evaluation config {path} does not exist")
    overrides = list(overrides)
    if path.parent != CONFIG_DIR.resolve():
        overrides.append(f"hydra.searchpath=[file://{CONFIG_DIR}]")
    try:
        with initialize_config_dir(str(path.parent), version_base="1.3"):
            cfg = compose(path.stem, overrides=overrides)
        return OmegaConf.to_container(cfg, resolve=True)
    except (HydraException, OmegaConfBaseException) as err:
        raise SystemExit(f"evaluation config: {' '.join(str(err).split())}") from None


def check_config(cfg: dict) -> dict:
    """The evaluation settings (a composed config as a dict), before anything flies: every key's rule
    (``EvalConfig``'s checks), then the rules across keys; a broken one is a ``SystemExit`` naming the key."""
    try:
        check_values("evaluate", cfg)
    except ConfigError as err:
        raise SystemExit(f"evaluation config: {err}") from None
    st = cfg.get("seed_table")
    if st is not None:
        shape = ("evaluation config: seed_table must be null or {name: NAME, groups: {baseline: GROUP, proposed: "
                 "GROUP[, ROW: GROUP ...]}, out_dir: DIR[, tuning: FILE.json]}")
        if not isinstance(st, dict) or not st or set(st) - {"name", "groups", "out_dir", "tuning"}:
            raise SystemExit(f"{shape}, got {st!r:.80}")
        for key in ("name", "out_dir", "tuning"):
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
    if st is not None and st.get("tuning"):
        check_tuning_table(st["tuning"], groups, flown)
    try:  # choices are made on validation maps: no test map, no training maze, no generalisation map
        check_role(cfg.get("role", "test"), flown)
    except ValueError as err:
        raise SystemExit(f"evaluation config (role: {cfg.get('role', 'test')!s:.20}): {err}") from None
    return cfg


def check_tuning_table(path: str, groups: dict, flown: list[str]) -> None:
    """``seed_table.tuning``: a JSON file with the ``"tuning"`` and ``"winner"`` blocks that names a winner for
    every row, and the fresh test maps among the maps flown (the tuned Table I has a ``"fresh"`` block)."""
    from vertinav.eval.seed_table import check_tuning_block
    from vertinav.eval.splits import FRESH_TEST_MAPS

    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as err:
        raise SystemExit(f"evaluation config: seed_table.tuning={path}: not a readable JSON file ({err})") from None
    try:  # the tuned table's own rules (final_table checks them again on the rows flown)
        check_tuning_block(data, groups, flown, FRESH_TEST_MAPS)
    except ValueError as err:
        raise SystemExit(f"evaluation config: seed_table.tuning={path}: {err}") from None


def apply_quick(cfg: dict, given: set[str]) -> dict:
    """With ``quick``: :data:`QUICK`'s values for the keys the command line (``given``) does not set; the
    generalisation maps' trials only where the config flies them. Prints what it cuts."""
    if not cfg.get("quick"):
        return cfg
    applied = []
    for key, value in QUICK.items():
        head, _, leaf = key.partition(".")
        if key in given or (leaf and (head in given or not isinstance(cfg.get(head), dict))):
            continue
        if leaf:
            cfg[head] = {**cfg[head], leaf: value}
        else:
            cfg[key] = value
        applied.append(f"{key}={value}")
    if applied:
        print("quick look: " + ", ".join(applied) + " (quick=false flies the config's protocol)", flush=True)
    return cfg


def method_flights(methods: dict, infos: dict) -> dict:
    """The env each method flies (``vertinav.eval.protocol.policy_flight``): an agent the one its policy file
    describes (control rate, physics step, dynamics, actions, camera, frames, image and depth range).

    ``methods``: the config's methods (name -> file, None for the random policy); ``infos``: agent ->
    ``load_q_network``'s info. Agents may differ in their observation pipeline (frame stack, image size, depth
    range): each sees its own. Agents of different simulator settings fly different trials, so they are refused,
    naming the config keys that differ. The random policy, which reads no observation, flies the agents'
    simulator (with no agent, the defaults).
    """
    default = policy_flight({"config": {}, "frames": 6, "image": dict(DEFAULT_PIPELINE["image"])})
    flights = {m: policy_flight(info) for m, info in infos.items()}
    if flights:
        (first, flight0), *others = flights.items()
        for method, flight in others:
            differ = [k for k in flight_differences(flight0, flight) if k.startswith("env.sim.")]
            if differ:
                raise SystemExit(f"the agents were trained with different simulator settings ({first} and {method} "
                                 f"differ in {', '.join(differ)}): they would fly different trials; evaluate them "
                                 "separately")
        default = flight0
    return {m: flights.get(m, default) for m in methods}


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


def fly(cfg: dict, config: Path, pristine: dict) -> dict:
    """Fly a checked config (:func:`check_config`): every (map, method) job, then the tables and pictures.

    ``config``: the config file composed; ``pristine``: it composed without overrides (:func:`check_outputs`).
    Returns the summary: map -> method -> TD, T, collisions, net progress, bars crossed."""
    check_outputs(cfg, config, pristine, CONFIG_DIR, DOCS)  # committed results: refused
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
    flights = method_flights(cfg["methods"], {m: a[1] for m, a in agents.items() if a is not None})

    t_start = time.perf_counter()
    eval_maps = [(m, cfg["trials"]) for m in cfg["maps"]]
    if cfg.get("generalisation"):
        eval_maps += [(f"procedural:{s}", cfg["generalisation"]["trials"]) for s in cfg["generalisation"]["seeds"]]
    # one job per (map, method); agents first, since they fly longest
    jobs = [(m, method, trials, cfg, flights[method]["image"], flights[method]["frames"],
             flights[method]["sim"]["camera"], flights[method]["sim"]) for m, trials in eval_maps for method in agents]
    jobs.sort(key=lambda j: cfg["methods"][j[1]] is None)
    n_jobs = max(1, min(int(cfg["jobs"]), len(jobs)))
    backend = cfg.get("backend", "local")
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
    summary, all_rows, paths_by_map = summary_table(eval_maps, list(agents), results_by_job)
    elapsed = time.perf_counter() - t_start
    write_outputs(out, cfg, summary, all_rows, paths_by_map, elapsed)
    write_seed_tables(out, cfg, all_rows)
    print(f"evaluation took {elapsed:.0f} s; results in {out}/")
    return summary


# ------------------------------------------------------------------------------------ the command line
_HELP_FLAGS = ("--help", "-h", "--hydra-help", "--version", "--shell-completion", "-sc", "--info", "-i", "--cfg", "-c")


def _config_file(name: str, config_dir: str | None) -> Path | None:
    """The file ``--config-name NAME`` composes: ``--config-dir``'s first, as Hydra searches, else recipes/config's."""
    stem = name[:-5] if name.endswith(".yaml") else name
    for folder in ([Path(config_dir)] if config_dir else []) + [CONFIG_DIR]:
        if (folder / f"{stem}.yaml").is_file():
            return (folder / f"{stem}.yaml").resolve()
    return None


def _hydra_args(argv: list[str]):
    from hydra._internal.utils import get_args_parser

    return get_args_parser().parse_known_args(argv)


def check_command_line(argv: list[str]) -> None:
    """The command line before Hydra runs: a known ``--config-name``, no option of the old command line, every
    override a key of ``EvalConfig`` of its type, and the config composing with them; else ``SystemExit``
    with one line."""
    if any(a in _HELP_FLAGS or a.startswith(("--info=", "--shell-completion=", "--cfg=")) for a in argv):
        return
    args, unknown = _hydra_args(argv)
    flags = [a for a in unknown if a.startswith("-")]
    if flags:
        raise SystemExit(f"{flags[0]} is not an option of evaluate.py: settings are keys, e.g. quick=true, "
                         "trials=N, 'maps=[map_a,map_b]', generalisation=null (`python recipes/evaluate.py --help`)")
    name = args.config_name or "evaluate"
    config = _config_file(name, args.config_dir)
    if config is None:
        known = sorted(p.stem for p in CONFIG_DIR.glob("*.yaml") if p.stem == "evaluate" or
                       "- evaluate\n" in p.read_text() or "\nrole: " in p.read_text())
        raise SystemExit(f"no evaluation config {name!r} in {CONFIG_DIR}; known: {known}")
    overrides = list(args.overrides or [])
    try:
        check_overrides(EvalConfig, overrides, "evaluate")  # a mistyped key gets "did you mean"; types
    except ConfigError as err:
        raise SystemExit(f"evaluation config: {err}") from None
    load_config(config, overrides)  # the composition's own errors (a key to add with +) as one line


def evaluate(cfg) -> dict:
    """The ``@hydra.main`` task: the composed ``cfg`` checked (``quick`` applied), then :func:`fly`."""
    from hydra import compose
    from hydra.core.hydra_config import HydraConfig
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    hc = HydraConfig.get()
    given = {o.key_or_group for o in OverridesParser.create().parse_overrides(list(hc.overrides.task))}
    plain = check_config(apply_quick(OmegaConf.to_container(cfg, resolve=True), given))
    args, _ = _hydra_args(sys.argv[1:])
    config = _config_file(hc.job.config_name, args.config_dir) or CONFIG_DIR / f"{hc.job.config_name}.yaml"
    pristine = OmegaConf.to_container(compose(hc.job.config_name), resolve=True)
    return fly(plain, config, pristine)


@hydra.main(config_path=str(CONFIG_DIR), config_name="evaluate", version_base="1.3")
def hydra_main(cfg) -> None:
    keep_outcome(evaluate)(cfg)  # the summary, or the task's exception, leave Hydra for main()


def main(argv=None) -> dict | None:
    """``argv``: the command line (default: ``sys.argv[1:]``); returns the summary (None for ``--help`` and
    Hydra's other flags). Bad settings end in ``SystemExit(<one line>)``; the library's errors (a map, a
    checkpoint) are raised as they are (:func:`run` makes them one line)."""
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    check_command_line(sys.argv[1:])
    return call_hydra(hydra_main)


def run(argv=None) -> int:
    """The command line: :func:`main`, its errors as one line and a non-zero exit status.

    Bad input (a config, map or checkpoint error) ends with ``evaluate: <message>`` and status 1
    (``HYDRA_FULL_ERROR=1``: the traceback); an ``OSError`` with ``error: <what>: <path>`` and status 2;
    Ctrl-C with ``evaluate: interrupted`` and status 130 (``vertinav.cli.one_line_errors``).
    """
    from vertinav.cli import one_line_errors

    with one_line_errors("evaluate"):
        try:
            main(argv)
            return 0
        except (MapError, ConfigError, CheckpointError) as err:  # bad input: one line
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            sys.exit(f"evaluate: {err}")


if __name__ == "__main__":
    sys.exit(run())
