"""Train a grid of runs as Ray tasks, fly each through the Table I protocol, one table (docs/scale-out.md).

    python recipes/sweep.py [recipe=NAME] [recipe_dir=DIR] ['train=["KEY=VALUE",...]'] [KEY=VALUE ...]
    python recipes/sweep.py recipe=smoke 'seeds=[0,1]' sweep_dir=runs/sweep_smoke
    python recipes/sweep.py 'seeds=[0,1,2,3]' 'grid={recipe: [d3qn, baseline]}' evaluation.trials=12
    python recipes/sweep.py recipe=smoke 'seeds=[0,1]' 'grid={optim.lr: [1e-4, 2.5e-4], loss.n_steps: [1, 3]}'
    python recipes/sweep.py recipe=combined recipe_dir=studies/config 'train=["env.image.size=[12,16]","network.geometry=patch4"]'
    python recipes/sweep.py recipe=smoke address=auto ...        # join this machine's `ray start` cluster
    python recipes/sweep.py recipe=smoke address=HEAD_IP:6379 ... # join that Ray cluster (docs/scale-out.md)

``@hydra.main`` over recipes/config/sweep.yaml, typed by ``SweepConfig`` (``vertinav/eval/config.py``;
``--help`` lists each key with its type and rule, a mistyped one gets "did you mean"; ``evaluation.KEY`` is
a key of evaluate.py's ``EvalConfig``). ``recipe`` is the training config (recipes/config: d3qn, baseline,
smoke, ...; with ``recipe_dir=studies/config`` also those), ``train`` its overrides given to every run, each
a quoted string (Hydra's grammar takes no ``=`` in an unquoted list item): ``'train=["optim.lr=1e-4"]'``;
each is a key of the training schema, checked before anything runs. The old command line is refused
with the new form: ``--config-name smoke`` is ``recipe=smoke``, ``--config-dir DIR`` is ``recipe_dir=DIR``,
a bare ``optim.lr=1e-4`` is ``'train=["optim.lr=1e-4"]'``.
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
system error (read-only, full, a name too long), a bad key or value of the command line; other bad input
ends with its message and status 1. Grid points are keyed by their resolved values: a value given twice,
or two points that compose the same training config, are refused.
"""

from __future__ import annotations

import os
import re
import signal
import sys
from dataclasses import fields
from pathlib import Path

import hydra

from vertinav.eval.config import SweepConfig, call_hydra, check_command_line, keep_outcome  # registers the schemas

RECIPES = Path(__file__).resolve().parent
CONFIG_DIR = RECIPES / "config"
SWEEP_KEYS = tuple(f.name for f in fields(SweepConfig))  # the sweep's own keys; the recipe's go in train
PER_RUN = {"seed": "seeds=[...]", "name": "the grid point and seed", "run_dir": "sweep_dir",
           "threads": "resources.threads"}
OLD_FLAGS = {"--config-name": "recipe", "-cn": "recipe", "--config-dir": "recipe_dir", "-cd": "recipe_dir",
             "--config-path": "recipe_dir", "-cp": "recipe_dir"}
_KEY = re.compile(r"^[~+]*([A-Za-z_][A-Za-z0-9_]*)((?:\.[A-Za-z_][A-Za-z0-9_]*)*)")
HELP = "`python recipes/sweep.py --help` lists every key"


def _quoted(items: list[str]) -> str:
    return "'train=[" + ",".join('"' + i.replace('"', '\\"') + '"' for i in items) + "]'"


def check_argv(argv: list[str]) -> list[str]:
    """The sweep overrides of ``argv``; the old command line (``--config-name``, ``--config-dir``, a bare
    override of the training recipe) is a :class:`ConfigError` that gives the new form."""
    from vertinav.checks import ConfigError
    from vertinav.eval.config import EvalConfig, check_overrides, suggest

    overrides, it = [], iter(argv)
    for arg in it:
        flag, eq, value = arg.partition("=")
        if flag in OLD_FLAGS:
            value = value if eq else next(it, "NAME" if OLD_FLAGS[flag] == "recipe" else "DIR")
            key = OLD_FLAGS[flag]
            raise ConfigError(f"{flag} {value}: the training recipe is a sweep key now: give {key}={value} "
                              + ("(the training config)" if key == "recipe" else
                                 "(a folder of more training configs, e.g. studies/config)") + f"; {HELP}")
        if arg.startswith("-"):
            continue  # --help, --cfg, ...: Hydra's (check_command_line refuses any other)
        m = _KEY.match(arg)
        if m is None:
            continue  # not KEY=VALUE: check_command_line says so
        top, dotted = m.group(1), m.group(1) + m.group(2)
        if top in PER_RUN:
            raise ConfigError(f"{top} is set for each run by the sweep ({PER_RUN[top]}); do not give {arg!r}")
        if top not in SWEEP_KEYS:
            raise ConfigError(f"'{arg}': {dotted} is not a sweep key{suggest(SweepConfig, dotted)}; an override of "
                              f"the training recipe goes in train, each quoted: {_quoted([arg])}; {HELP}")
        if top == "train":
            train_items(arg)  # a grammar error of the list gets the quoted form
        overrides.append(arg)
    try:  # evaluation.KEY: a key of evaluate.py's schema
        check_overrides(EvalConfig, [re.sub(r"^([~+]*)evaluation\.", r"\1", o) for o in overrides
                                     if re.match(r"^[~+]*evaluation\.", o)], "evaluate")
    except ConfigError as err:
        raise ConfigError(f"evaluation.KEY is a key of evaluate.py: {err}") from None
    return overrides


def train_items(arg: str) -> list[str]:
    """The items of a ``train=[...]`` override; one Hydra cannot read is a :class:`ConfigError` with the quoted form."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from vertinav.checks import ConfigError

    try:
        value = OverridesParser.create().parse_overrides([arg])[0].value()
    except Exception:  # noqa: BLE001 - Hydra's grammar error
        value = None
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"'{arg[:60]}': train is a list of quoted KEY=VALUE strings, e.g. "
                          f"{_quoted(['optim.lr=1e-4', 'env.image.size=[12,16]'])}")
    return value


def check_train(train: list[str]) -> None:
    """Each of the sweep's ``train`` overrides: KEY=VALUE, a key of the training schema, not set per run."""
    from vertinav.eval.config import suggest
    from vertinav.training.config import ConfigError, check_overrides

    for item in train:
        m = _KEY.match(item)
        if m is None or "=" not in item and not item.startswith("~"):
            raise ConfigError(f"train: {item!r} is not a KEY=VALUE override of the training recipe")
        top = m.group(1)
        if top in PER_RUN:
            raise ConfigError(f"train: {top} is set for each run by the sweep ({PER_RUN[top]}); do not give {item!r}")
        if top in SWEEP_KEYS:
            raise ConfigError(f"train: {item!r}: {top} is a sweep key: give it outside train")
    try:
        check_overrides(list(train))
    except ConfigError as err:  # a key of neither: maybe a mistyped sweep key
        hint = next((h for h in (suggest(SweepConfig, _KEY.match(o).group(1)) for o in train if _KEY.match(o))
                     if h), "")
        raise ConfigError(f"train: {err}" + (f"; or a sweep key{hint}" if hint else "")) from None


def compose(name: str, overrides: list[str], extra_dir: str | None = None):
    """The training recipe ``name`` as recipes/d3qn.py [--config-dir extra_dir] composes it; an error is one line."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from vertinav.training.config import compose_recipe

    try:
        return compose_recipe(name, overrides, extra_dir=extra_dir)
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
    """(runs, SweepSettings) of a command line, as :func:`main` reads it: every config composed and checked,
    nothing started; a refusal is a ``SystemExit`` with its message."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from vertinav.checks import ConfigError as SettingError
    from vertinav.eval.config import check_overrides
    from vertinav.training.config import compose_recipe

    try:
        overrides = check_argv(list(argv))
        check_overrides(SweepConfig, overrides, "sweep")  # a mistyped sweep key gets "did you mean"
    except SettingError as err:
        raise SystemExit(f"sweep: {err}") from None
    try:
        cfg = compose_recipe("sweep", overrides)
    except (HydraException, OmegaConfBaseException) as err:
        raise SystemExit(f"sweep: {err}") from None
    return plan_sweep(cfg)


def plan_sweep(cfg):
    """(runs, SweepSettings) of the composed sweep config: every run's config composed and checked."""
    from omegaconf import OmegaConf

    from vertinav.envs.maps import MapError, load_map
    from vertinav.eval.splits import check_role
    from vertinav.training.config import ConfigError, check_config_name, check_overrides, validate
    from vertinav.distributed.cluster import ray_init_args
    from vertinav.distributed.sweep import RECIPE_KEY, Run, SweepError, SweepSettings, check_resumable, plan_runs

    from vertinav.checks import ConfigError as SettingError
    from vertinav.eval.config import TRIAL_METRICS, check_values

    s = OmegaConf.to_container(cfg, resolve=True)
    try:
        check_values("sweep", s)  # each sweep key's rule (SweepConfig's checks)
    except SettingError as err:
        raise SystemExit(f"sweep: {err}") from None
    name, train_ovr = str(s["recipe"]), [str(t) for t in s["train"]]
    config_dir = str(Path(s["recipe_dir"]).resolve()) if s["recipe_dir"] else None
    if config_dir and not Path(config_dir).is_dir():
        raise SystemExit(f"recipe_dir={s['recipe_dir']}: not a folder (a folder of training configs, "
                         "e.g. studies/config)")
    recipes = [str(r) for r in (s["grid"] or {}).get(RECIPE_KEY, [name])]
    try:
        check_config_name(name, [config_dir] if config_dir else [], flag="recipe=")
        for recipe in recipes:
            check_config_name(recipe, [config_dir] if config_dir else [], flag="grid.recipe: ")
        check_train(train_ovr)
    except ConfigError as err:
        raise SystemExit(f"training recipe: {err}") from None
    base = compose(name, train_ovr, config_dir)
    sweep_dir = Path(s["sweep_dir"] or f"runs/sweep_{name}").resolve()
    try:
        runs = plan_runs(s["seeds"], s["grid"], sweep_dir, str(base.name), int(s["resources"]["threads"]), name)
        trained: dict[str, Run] = {}  # each run's resolved training config (its folder aside) -> the run
        for run in runs:  # every run's config composes and validates, before Ray starts
            check_overrides(run.overrides)
            run_cfg = compose(run.recipe, train_ovr + run.overrides, config_dir)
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


@hydra.main(config_path=str(CONFIG_DIR), config_name="sweep", version_base="1.3")
def hydra_main(cfg) -> None:
    keep_outcome(lambda c: c)(cfg)  # the composed config leaves Hydra: the sweep runs outside it (main)


def main(argv=None) -> int:
    """``argv``: the overrides (default: ``sys.argv[1:]``); returns the exit status. A bad key or value, or the
    old command line, ends in one line and status 2 before anything is composed."""
    from vertinav.checks import ConfigError
    from vertinav.cli import fail, one_line_errors
    from vertinav.distributed.sweep import SweepError

    command = argv is None
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    try:
        check_argv(sys.argv[1:])
    except ConfigError as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        fail(str(err))
    check_command_line("sweep", sys.argv[1:])  # unknown key ("did you mean"), wrong type: before Hydra
    cfg = call_hydra(hydra_main)
    if cfg is None:  # --help, --cfg, ...: Hydra printed it
        return 0
    # bad input, the file system (read-only, full, a name too long) and Ctrl-C: one line, never a traceback
    with one_line_errors("sweep", extra=(SweepError,)):
        return sweep(cfg, command)


def sweep(cfg, command: bool = False) -> int:
    from vertinav.distributed import sweep as machinery

    runs, settings = plan_sweep(cfg)
    if command:  # a command: Ctrl-C stops the sweep even if its parent ignored or blocked SIGINT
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
