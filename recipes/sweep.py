"""Train a grid of runs as Ray tasks, fly each through the Table I protocol, one table (docs/scale-out.md).

    python recipes/sweep.py [--config-name RECIPE] [--config-dir DIR] [sweep keys] [recipe overrides]
    python recipes/sweep.py --config-name smoke 'seeds=[0,1]' sweep_dir=runs/sweep_smoke
    python recipes/sweep.py 'seeds=[0,1,2,3]' 'grid={recipe: [d3qn, baseline]}' evaluation.trials=12
    python recipes/sweep.py --config-name smoke 'seeds=[0,1]' 'grid={optim.lr: [1e-4, 2.5e-4], loss.n_steps: [1, 3]}'
    python recipes/sweep.py --config-name smoke address=auto ...        # join this machine's `ray start` cluster
    python recipes/sweep.py --config-name smoke address=HEAD_IP:6379 ... # join that Ray cluster (docs/scale-out.md)

RECIPE is a config of the training recipe (recipes/config: d3qn, baseline, smoke, ...; with
``--config-dir studies/config`` also those). The sweep keys are those of
recipes/config/sweep.yaml (seeds, grid, sweep_dir, address, ray, resources, evaluation,
eval_generalisation, compare), typed by ``SweepConfig`` (``vertinav/eval/config.py``; ``--help`` lists
each with its type and rule, a mistyped one gets "did you mean"; ``evaluation.KEY`` is a key of
evaluate.py's ``EvalConfig``); every other ``key=value`` is an override of the recipe, given to
every run (not ``@hydra.main``: its ``--config-name`` is the training recipe's, not a sweep config's).
A grid key ``recipe`` picks the training config of its points (``{recipe: [d3qn, baseline]}``),
every other grid key is a recipe override. Each (grid point, seed) is one run,
``sweep_dir/<group>_s<seed>``, trained by
``recipes/d3qn.py`` in a Ray task (``resources.num_cpus``, ``resources.num_gpus``,
``resources.threads`` torch threads); a run with a checkpoint resumes from it, a finished one is
not trained again. Each finished run then flies ``evaluation.maps`` (``evaluation.trials`` each)
as one Ray task per map. Writes ``sweep_dir/sweep.md``, ``sweep.json`` (per-run means, seed
means per group, the ratio of seed means of ``compare.pair`` with a seed-bootstrap 95 %
interval) and ``trials.csv`` (``table_name`` renames them). The last line printed is
``seeds_done=N``: runs trained and evaluated. Exit status 0 when every run got there, 1 when a run
failed (an ``error:`` line on stderr names them), 130 when stopped by Ctrl-C (every training run writes
its checkpoint first), 2 for a refused start: ``sweep_dir`` in use by another sweep (its pid), a file
system error (read-only, full, a name too long), bad input. Grid points are keyed by their resolved
values: a value given twice, or two points that compose the same training config, are refused.
"""

from __future__ import annotations

import os
import re
import signal
import sys
from dataclasses import fields
from pathlib import Path

from vertinav.eval.config import SweepConfig  # registers the schemas of sweep.yaml and of its evaluation

RECIPES = Path(__file__).resolve().parent
CONFIG_DIR = RECIPES / "config"
SWEEP_KEYS = tuple(f.name for f in fields(SweepConfig))  # the sweep's own keys; any other is the recipe's
PER_RUN = {"seed": "seeds=[...]", "name": "the grid point and seed", "run_dir": "sweep_dir",
           "threads": "resources.threads"}
_KEY = re.compile(r"^[~+]*([A-Za-z_][A-Za-z0-9_]*)")


def parse_args(argv: list[str]) -> tuple[str, str | None, list[str], list[str]]:
    """(config name, config dir, sweep overrides, recipe overrides)."""
    name, config_dir, sweep, train = "d3qn", None, [], []
    it = iter(argv)
    for arg in it:
        if arg in ("-h", "--help"):
            from vertinav.eval.config import help_text

            print(__doc__ + "\n" + help_text("sweep", hydra=False))  # every sweep key, its type and rule
            raise SystemExit(0)
        if arg.startswith("--config-name") or arg.startswith("--config-dir"):
            flag, _, value = arg.partition("=")
            value = value or next(it, None)
            if not value:
                raise SystemExit(f"{flag} needs a value")
            if flag == "--config-name":
                name = value
            elif flag == "--config-dir":
                config_dir = str(Path(value).resolve())
            else:
                raise SystemExit(f"unknown option {arg!r}")
            continue
        if arg.startswith("-"):
            raise SystemExit(f"unknown option {arg!r} (options: --config-name, --config-dir)")
        m = _KEY.match(arg)
        if m is None or "=" not in arg and not arg.startswith("~"):
            raise SystemExit(f"{arg!r} is not a key=value override")
        key = m.group(1)
        if key in SWEEP_KEYS:
            sweep.append(arg)
        elif key in PER_RUN:
            raise SystemExit(f"{key} is set for each run by the sweep ({PER_RUN[key]}); do not give {arg!r}")
        else:
            train.append(arg)
    return name, config_dir, sweep, train


def compose(config_dir: Path | str, name: str, overrides: list[str], extra_dir: str | None = None):
    from hydra import compose as hydra_compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    if extra_dir:  # as recipes/d3qn.py --config-dir DIR: the recipes of DIR and of recipes/config are both found
        if (Path(config_dir) / f"{name}.yaml").exists():
            beside = CONFIG_DIR                                   # DIR's recipe, whose defaults name recipes/config's
        else:
            config_dir, beside = CONFIG_DIR, Path(extra_dir).resolve()   # recipes/config's (d3qn, baseline)
        overrides = [*overrides, f"hydra.searchpath=[file://{beside}]"]
    try:
        with initialize_config_dir(str(config_dir), version_base="1.3"):
            return hydra_compose(name, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as err:
        raise SystemExit(f"config {name}: {err}") from None


def check_simulator(run_name: str, run_cfg):
    """The simulator's settings of a run (``env.sim``), as the env would check them when built."""
    from omegaconf import OmegaConf

    from vertinav.envs.config import ConfigError as EnvConfigError, env_config
    from vertinav.envs.rewards import make_reward

    try:
        sim = env_config(OmegaConf.to_container(run_cfg.env.sim, resolve=True))
        make_reward(sim["reward"], sim["reward_params"], sim["reward_readings"])
    except EnvConfigError as err:
        raise SystemExit(f"{run_name}: env: {err}") from None
    except (ValueError, TypeError) as err:
        raise SystemExit(f"{run_name}: env.sim.reward / reward_params / reward_readings: {err}") from None


def resolved_key(run_cfg) -> str:
    """A run's training config as resolved, without its name and folder: equal for two points that train alike."""
    import json

    from omegaconf import OmegaConf

    resolved = OmegaConf.to_container(run_cfg, resolve=True)
    for key in ("name", "run_dir"):
        resolved.pop(key, None)
    return json.dumps(resolved, sort_keys=True, default=str)


def prepare(argv: list[str]):
    """(runs, SweepSettings) of a command line: every config composed and checked, nothing started."""
    from omegaconf import OmegaConf

    from vertinav.envs.maps import MapError, load_map
    from vertinav.eval.splits import check_role
    from vertinav.training.config import ConfigError, check_config_name, check_overrides, validate
    from vertinav.distributed.cluster import ray_init_args
    from vertinav.distributed.sweep import RECIPE_KEY, Run, SweepError, SweepSettings, check_resumable, plan_runs

    from vertinav.checks import ConfigError as SettingError
    from vertinav.eval.config import TRIAL_METRICS, EvalConfig, check_values, suggest
    from vertinav.eval.config import check_overrides as check_sweep_overrides

    name, config_dir, sweep_ovr, train_ovr = parse_args(list(argv))
    recipe_dir = config_dir or str(CONFIG_DIR)
    try:  # a mistyped sweep key gets "did you mean", a value of the wrong type its key's type
        check_sweep_overrides(SweepConfig, sweep_ovr, "sweep")
    except SettingError as err:
        raise SystemExit(f"sweep: {err}") from None
    try:  # evaluation.KEY: a key of evaluate.py's schema
        check_sweep_overrides(EvalConfig, [re.sub(r"^([~+]*)evaluation\.", r"\1", o) for o in sweep_ovr
                                           if re.match(r"^[~+]*evaluation\.", o)], "evaluate")
    except SettingError as err:
        raise SystemExit(f"sweep: evaluation.KEY is a key of evaluate.py: {err}") from None
    # importing vertinav.training.config registered the recipes' schema: keys and types are checked as d3qn.py does
    cfg = compose(CONFIG_DIR, "sweep", sweep_ovr)
    s = OmegaConf.to_container(cfg, resolve=True)
    try:
        check_values("sweep", s)  # each sweep key's rule (SweepConfig's checks)
    except SettingError as err:
        raise SystemExit(f"sweep: {err}") from None
    recipes = [str(r) for r in (s["grid"] or {}).get(RECIPE_KEY, [name])]
    try:
        for recipe in recipes:
            check_config_name(recipe, [config_dir] if config_dir else [])
        check_overrides(train_ovr)
    except ConfigError as err:  # a key of neither: maybe a mistyped sweep key
        hint = next((h for h in (suggest(SweepConfig, _KEY.match(o).group(1)) for o in train_ovr if _KEY.match(o))
                     if h), "")
        raise SystemExit(f"training recipe: {err}" + (f"; or a sweep key{hint}" if hint else "")) from None
    base = compose(recipe_dir, name, train_ovr, config_dir)
    sweep_dir = Path(s["sweep_dir"] or f"runs/sweep_{name}").resolve()
    try:
        runs = plan_runs(s["seeds"], s["grid"], sweep_dir, str(base.name), int(s["resources"]["threads"]), name)
        trained: dict[str, Run] = {}  # each run's resolved training config (its folder aside) -> the run
        for run in runs:  # every run's config composes and validates, before Ray starts
            check_overrides(run.overrides)
            run_cfg = compose(recipe_dir, run.recipe, train_ovr + run.overrides, config_dir)
            validate(run_cfg)
            check_simulator(run.name, run_cfg)
            same = trained.setdefault(resolved_key(run_cfg), run)
            if same is not run:
                raise SweepError(f"grid points {same.grid_point or same.recipe} and {run.grid_point or run.recipe} "
                                 f"compose the same training config ({same.name} and {run.name} would train one run "
                                 "twice): give each point once")
            run.total_frames = int(run_cfg.collector.total_frames)
            run.frames = check_resumable(run, run_cfg)
    except (SweepError, ConfigError) as err:
        raise SystemExit(str(err)) from None
    groups = list(dict.fromkeys(r.group for r in runs))
    pair = s["compare"]["pair"] or (groups[:2] if len(groups) >= 2 else None)
    if pair is not None and (len(pair) != 2 or not set(pair) <= set(groups)):
        raise SystemExit(f"compare.pair={pair}: must name two of the groups {groups}")
    table_name = str(s["table_name"])
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", table_name):
        raise SystemExit(f"table_name={table_name!r}: letters, digits, '_', '.' and '-' only (a file name)")
    if s["compare"]["metric"] not in TRIAL_METRICS:
        raise SystemExit(f"compare.metric={s['compare']['metric']!r}: must be one of {', '.join(TRIAL_METRICS)}")
    ev = s["evaluation"]
    maps = [(m, int(ev["trials"])) for m in ev["maps"]]
    if s["eval_generalisation"] and ev.get("generalisation"):
        maps += [(f"procedural:{g}", int(ev["generalisation"]["trials"])) for g in ev["generalisation"]["seeds"]]
    for m, _ in maps:  # an unknown map fails before any training
        try:
            load_map(m)
        except MapError as err:
            raise SystemExit(f"evaluation.maps: {err}") from None
    try:  # an ablation (role validation): choices are made here, never on a test map
        check_role(ev.get("role", "test"), (m for m, _ in maps))
    except ValueError as err:
        raise SystemExit(f"evaluation.role={ev.get('role', 'test')!s:.20}: {err}") from None
    # address null: the cluster of RAY_ADDRESS, or a new Ray on this machine, even where `ray start` left one running
    local = {"include_dashboard": bool(s["ray"]["include_dashboard"])}
    if s["ray"]["num_cpus"]:
        local["num_cpus"] = int(s["ray"]["num_cpus"])
    try:
        ray_init = ray_init_args(s["address"], "address", **local)
    except ValueError as err:
        raise SystemExit(str(err)) from None
    if ray_init["address"] == "local" and s["ray"]["worker_niceness"] is not None:  # read by the raylet ray.init starts
        os.environ["RAY_worker_niceness"] = str(int(s["ray"]["worker_niceness"]))
    cmd = [sys.executable, str(RECIPES / "d3qn.py"), *(["--config-dir", config_dir] if config_dir else [])]
    settings = SweepSettings(recipe_cmd=cmd, train_overrides=train_ovr, sweep_dir=str(sweep_dir),
                             num_cpus=s["resources"]["num_cpus"], num_gpus=s["resources"]["num_gpus"],
                             eval_num_cpus=s["resources"]["eval_num_cpus"], eval_cfg=ev, eval_maps=maps,
                             metric=s["compare"]["metric"], pair=pair,
                             bootstrap_samples=int(s["compare"]["bootstrap_samples"]),
                             bootstrap_seed=int(s["compare"]["bootstrap_seed"]), ray_init=ray_init,
                             table_name=table_name)
    print(f"sweep: {len(runs)} runs of {name} ({len(groups)} groups x {len(s['seeds'])} seeds) in {sweep_dir}; "
          f"{len(maps)} evaluation maps", flush=True)
    return runs, settings


def main(argv=None) -> int:
    from vertinav.cli import one_line_errors
    from vertinav.distributed.sweep import SweepError

    # bad input, the file system (read-only, full, a name too long) and Ctrl-C: one line, never a traceback
    with one_line_errors("sweep", extra=(SweepError,)):
        return sweep(argv)


def sweep(argv=None) -> int:
    from vertinav.distributed import sweep as machinery

    runs, settings = prepare(sys.argv[1:] if argv is None else argv)
    if argv is None:  # a command: Ctrl-C stops the sweep even if its parent ignored or blocked SIGINT
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        signal.signal(signal.SIGINT, signal.default_int_handler)
    done, table = machinery.run_sweep(runs, settings)
    if table is None:  # stopped by Ctrl-C
        print(f"seeds_done={done}", flush=True)
        return 130
    print((Path(settings.sweep_dir) / f"{settings.table_name}.md").read_text())
    print(f"seeds_done={done}", flush=True)
    if done != len(runs):
        try:  # the plan written beside the table names the runs that failed
            import json

            plan = json.loads((Path(settings.sweep_dir) / f"{settings.table_name}.json").read_text())["plan"]
            failed = plan["failed"]
        except (OSError, ValueError, KeyError, TypeError):
            failed = None
        sys.stderr.write(f"error: {len(runs) - done} of {len(runs)} runs did not finish"
                         + (f" ({', '.join(failed)})" if failed else "")
                         + f"; their [failed] lines above say why; the table in {settings.sweep_dir} has the others\n")
        sys.stderr.flush()
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
