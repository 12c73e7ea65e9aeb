"""Typed schemas of the recipes besides training, and the machinery every recipe's command line shares.

Each recipe (``recipes/tables.py``, ``recipes/plots.py``, ...) is ``@hydra.main`` over a yaml in
``recipes/config`` whose defaults list starts with ``schema: <name>``: the dataclass registered here
under that name in Hydra's ``ConfigStore``. OmegaConf checks every value's type; a field's ``check``
(:mod:`vertinav.checks`) is its range rule, applied by :func:`validate` and printed by ``--help``, so
the rule is written once. Before Hydra runs, :func:`check_command_line` refuses a key the schema does
not have with "did you mean" and a value of the wrong type with the key's type, as the training
recipe does (:mod:`vertinav.training.cli`).

This module imports only Hydra, OmegaConf, :mod:`vertinav.checks` and the light modules that own allowed
values (map roles, Ray addresses): a recipe that draws a table does not load the simulator or torch to
check its command line.
"""

from __future__ import annotations

import difflib
import os
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from typing import Any, Dict, List, Optional, get_type_hints

from omegaconf import OmegaConf

from vertinav.checks import Check, ConfigError, above, at_least, check_number, number_rule, one_of, short, type_name
from vertinav.checks import is_mapping_type as _is_mapping
from vertinav.distributed.cluster import ADDRESS
from vertinav.eval.splits import ROLES

__all__ = ["ConfigError", "setting", "register", "schema_keys", "type_name", "suggest", "check_overrides",
           "check_command_line", "run_task", "validate", "check_values", "expand_inputs", "help_text", "Explained",
           "number", "keep_outcome", "call_hydra", "TablesConfig", "PlotsConfig", "PicturesConfig", "EvalConfig",
           "ExportPolicyConfig", "ReplayConfig", "SweepConfig", "TRIAL_METRICS", "SCHEMAS"]

SCHEMA_GROUP = "schema"
REQUIRED = "???"  # OmegaConf's mandatory value: the command line must give it

#: name -> (schema class, the recipe's usage line, notes printed under the keys)
SCHEMAS: dict[str, tuple[type, str, list[str]]] = {}


def setting(default: Any, doc: str, check: Check | None = None, rule: str = "") -> Any:
    """A schema field: its default (``REQUIRED``: the command line gives it), its meaning and its rule.

    ``check``: the value's rule (:mod:`vertinav.checks`), which :func:`validate` applies and ``--help``
    prints; ``rule``: words of a rule checked elsewhere (they replace the check's words in ``--help``).
    """
    meta = {"doc": doc, "rule": rule or (check.rule if check is not None else ""), "check": check}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


class Explained(Check):
    """A rule whose failure is told by ``explain(key, value)`` (the message, or ``None`` when the value keeps
    the rule): :func:`validate` raises that message, ``--help`` prints ``rule``."""

    def __init__(self, explain, rule: str, choices: tuple | None = None):
        super().__init__(lambda v: explain("value", v) is None, rule, choices)
        self.explain = explain


def number(low=None, high=None, *, low_open: bool = False, high_open: bool = False, integer: bool = False,
           unit: str = "", allow_none: bool = False) -> Explained:
    """A finite number (an integer with ``integer``) within the bounds, told in the words of
    :func:`vertinav.checks.check_number` (``trials must be in [1, 100000], got 0``); ``allow_none``: or null."""
    def explain(key, value):
        if value is None and allow_none:
            return None
        try:
            check_number(key, value, low=low, high=high, low_open=low_open, high_open=high_open, integer=integer,
                         unit=unit)
        except ConfigError as err:
            return str(err)
        return None

    rule = (number_rule(low, high, low_open, high_open) if low is not None or high is not None else "finite") \
        + (f" {unit}" if unit else "")
    return Explained(explain, ("null or " if allow_none else "") + rule)


def register(name: str, cls: type, usage: str, notes: list[str] | None = None) -> type:
    """Store ``cls`` in Hydra's ConfigStore as ``schema/<name>`` and remember its help text."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group=SCHEMA_GROUP, name=name, node=cls, package="_global_")
    SCHEMAS[name] = (cls, usage, list(notes or []))
    return cls


# ------------------------------------------------------------------------------- keys, types, names
def schema_keys(cls, prefix: str = "") -> dict[str, tuple[Any, dict]]:
    """Every leaf key of the schema, dotted, with its type and metadata (doc, rule, check)."""
    hints = get_type_hints(cls)
    out = {}
    for f in fields(cls):
        tp, key = hints[f.name], prefix + f.name
        if is_dataclass(tp):
            out.update(schema_keys(tp, key + "."))
        else:
            out[key] = (tp, dict(f.metadata))
    return out


def _is_free(tp) -> bool:
    """A mapping or an untyped value (``Any``): keys under it are the value's, not the schema's."""
    return tp is Any or _is_mapping(tp)


def suggest(cls, key: str) -> str:
    """`` (did you mean groups?)`` for a mistyped key of ``cls``, or ``""``."""
    keys = list(schema_keys(cls))
    sections = sorted({k.rsplit(".", 1)[0] for k in keys if "." in k})
    match = difflib.get_close_matches(key, keys + sections, n=1, cutoff=0.6)
    if not match and "." in key:
        leaf = key.rsplit(".", 1)[1]
        match = difflib.get_close_matches(leaf, [k.rsplit(".", 1)[-1] for k in keys], n=1, cutoff=0.75)
        match = [k for k in keys if k.rsplit(".", 1)[-1] == match[0]][:1] if match else []
    return f" (did you mean {match[0]}?)" if match else ""


def _clip(text: str, n: int = 60) -> str:
    text = str(text)
    return text if len(text) <= n else text[: n - 3] + "..."


# ---------------------------------------------------------------------------------- the command line
def check_overrides(cls, overrides: list[str], prog: str, types: bool = True) -> None:
    """Command-line overrides against ``cls``, before Hydra composes anything.

    A key the schema does not have is a :class:`ConfigError` with "did you mean"; with ``types``, a value of
    the wrong type names the key and its type. Keys under a free-form mapping and ``hydra.*`` pass through.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf.errors import OmegaConfBaseException

    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except Exception:  # noqa: BLE001 - a grammar error: Hydra reports it with its position
        return
    keys = schema_keys(cls)
    free = [k for k, (tp, _) in keys.items() if _is_free(tp)]
    sections = {k.rsplit(".", 1)[0] for k in keys if "." in k}
    deleted = set()
    for o in parsed:
        key = o.key_or_group
        if o.is_delete():
            deleted.add(key)
        if key.split(".")[0] == "hydra" or key.split("@")[0] == SCHEMA_GROUP or o.is_delete():
            continue
        if o.is_add() and key in keys and key not in deleted:  # '~methods' '+methods={...}' replaces a mapping
            raise ConfigError(f"'{_clip(o.input_line)}': {key} is a setting already: give {key}=VALUE, without +")
        if any(key.startswith(p + ".") for p in free):
            continue
        if key not in keys and not (key in sections and not o.is_add()):
            what = "adds a key nothing reads" if o.is_add() or o.is_force_add() else "is not a setting of this recipe"
            raise ConfigError(f"'{_clip(o.input_line)}': {_clip(key)} {what}{suggest(cls, key)}; "
                              f"`python recipes/{prog}.py --help` lists every key")
        if o.is_sweep_override() or not types:
            continue
        value = o.value()
        if isinstance(value, str) and "${" in value:
            continue
        probe = OmegaConf.structured(cls)
        OmegaConf.set_struct(probe, not (key in keys and _is_free(keys[key][0])))  # a free mapping takes any key
        try:
            OmegaConf.update(probe, key, value, merge=True)
        except OmegaConfBaseException as err:
            if key not in keys:
                first = str(err).splitlines()[0] if str(err) else type(err).__name__
                raise ConfigError(f"'{_clip(o.input_line)}': {first}") from None
            tp, meta = keys[key]
            rule = f", {meta['rule']}" if meta.get("rule") else ""
            raise ConfigError(f"'{_clip(o.input_line)}': {key} must be {type_name(tp)}{rule}") from None


_NO_CHECK_FLAGS = ("--help", "-h", "--hydra-help", "--version", "--shell-completion", "-sc", "--info", "-i", "--cfg",
                   "-c")


def check_command_line(name: str, argv: list[str]) -> None:
    """The overrides on ``argv`` (``sys.argv[1:]``) against the schema ``name``; a bad one ends the process.

    Prints ``error: <line>`` and exits with status 2 (``HYDRA_FULL_ERROR=1``: raises)."""
    from vertinav.cli import fail

    if any(a in _NO_CHECK_FLAGS or a.startswith(("--info=", "--shell-completion=", "--cfg=")) for a in argv):
        return
    from hydra._internal.utils import get_args_parser

    args, unknown = get_args_parser().parse_known_args(argv)
    try:
        flags = [a for a in unknown if a.startswith("-")]
        if flags:
            raise ConfigError(f"{_clip(flags[0])} is not an option of {name}.py: its settings are KEY=VALUE "
                              f"(`python recipes/{name}.py --help` lists every key)")
        bare = [a for a in args.overrides or [] if "=" not in a and not a.startswith("~")]
        if bare:
            raise ConfigError(f"'{_clip(bare[0])}' is not a KEY=VALUE setting (a file too is given by its key; "
                              f"`python recipes/{name}.py --help` lists every key)")
        check_overrides(SCHEMAS[name][0], list(args.overrides or []), name)
    except ConfigError as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        fail(str(err))


def run_task(prog: str, task, cfg, check=None) -> None:
    """``task(check(prog, cfg))`` (``check``: :func:`validate`) inside :func:`vertinav.cli.one_line_errors`; a :class:`ConfigError` or a
    ``SystemExit`` of the task ends the process after leaving it, without its late import of the library's
    error types (torch, the simulator), so that a refused command ends at once."""
    from vertinav.cli import fail, one_line_errors

    outcome = None
    with one_line_errors(prog, extra=(ConfigError,)):
        try:
            task((check or validate)(prog, cfg))
        except SystemExit as stop:
            outcome = stop
        except ConfigError as err:
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            outcome = err
    if isinstance(outcome, SystemExit):
        raise outcome
    if outcome is not None:
        fail(str(outcome))


def validate(name: str, cfg) -> dict:
    """The composed ``cfg`` as a plain dict, every required key given and every field's rule kept.

    A :class:`ConfigError` names the first key that breaks its rule, with the rule."""
    cls, _, _ = SCHEMAS[name]
    missing = sorted(OmegaConf.missing_keys(cfg))
    if missing:
        keys = schema_keys(cls)
        raise ConfigError("; ".join(f"{k} is required: {keys[k][1]['doc']} ({type_name(keys[k][0])})"
                                    if k in keys else f"{k} is required" for k in missing)
                          + f" (`python recipes/{name}.py --help`)")
    return check_values(name, OmegaConf.to_container(cfg, resolve=True))


def check_values(name: str, plain: dict) -> dict:
    """``plain`` (a composed config as a dict) against every field's rule of the schema ``name``; returns it.

    A :class:`ConfigError` names the first key that breaks its rule: the check's own words
    (:class:`Explained`), else ``KEY must be RULE, got VALUE``."""
    cls, _, _ = SCHEMAS[name]
    for key, (tp, meta) in schema_keys(cls).items():
        check = meta.get("check")
        value = plain
        for part in key.split("."):
            value = value.get(part) if isinstance(value, dict) else None
        if check is not None and not check(value):
            told = check.explain(key, value) if isinstance(check, Explained) else None
            raise ConfigError(told or f"{key} must be {check.rule}, got {_clip(repr(value))}")
    return plain


# ------------------------------------------------------------------ a task's outcome out of Hydra
_OUTCOME: dict = {}


def keep_outcome(task):
    """``task`` (the body of a ``@hydra.main`` function) with its return value or exception kept for
    :func:`call_hydra`: Hydra would print an exception with its own trimmed traceback and exit 1, and drops the
    return value. ``SystemExit`` and ``KeyboardInterrupt`` pass as they are."""
    def body(cfg):
        try:
            _OUTCOME["value"] = task(cfg)
        except Exception as err:  # noqa: BLE001 - raised again by call_hydra, outside Hydra
            _OUTCOME["error"] = err

    return body


def call_hydra(hydra_main):
    """Run ``hydra_main()`` (whose body is :func:`keep_outcome`'s) and return its task's value, or raise its
    task's exception, as a plain call would."""
    _OUTCOME.clear()
    try:
        hydra_main()
        if "error" in _OUTCOME:
            raise _OUTCOME["error"]
        return _OUTCOME.get("value")
    finally:
        _OUTCOME.clear()


def expand_inputs(items) -> list[str]:
    """File list items in order, each with ``*``, ``?`` or ``[`` expanded to its sorted matches
    (``inputs=['studies/data/tuning/*.csv']``); a pattern that matches nothing is a :class:`ConfigError`."""
    import glob

    out = []
    for item in items or []:
        item = str(item)
        if any(c in item for c in "*?["):
            found = sorted(glob.glob(item))
            if not found:
                raise ConfigError(f"inputs: {item!r} matches no file")
            out += found
        else:
            out.append(item)
    return out


# --------------------------------------------------------------------------------------------- help
def help_text(name: str, hydra: bool = True) -> str:
    """``--help`` of a recipe: usage, then every key with its meaning, type and rule, then notes.

    ``hydra``: Hydra's help template (with the composed config and Hydra's flags); else plain text."""
    cls, usage, notes = SCHEMAS[name]
    lines = [usage, "", "Settings (KEY=VALUE; lists as [a,b], mappings as {k: v}):"]
    for key, (tp, meta) in schema_keys(cls).items():
        rule = f", {meta['rule']}" if meta.get("rule") else ""
        lines.append(f"    {key:<20} {meta['doc']} ({type_name(tp)}{rule})")
    lines += ["", *notes, "Errors show one line; HYDRA_FULL_ERROR=1 shows the traceback."]
    if not hydra:
        return "\n".join(lines)
    lines += ["", "Composed config (with your overrides):", "", "$CONFIG", "Hydra flags:", "$FLAGS_HELP"]
    return "\n".join(ln.replace("$", "$$") if not ln.startswith("$") else ln for ln in lines)


OmegaConf.register_new_resolver("vertinav_recipe_help", help_text, replace=True)


# ------------------------------------------------------------------------------------- the schemas
TABLE_MODES = ("validation", "tuning", "seeds", "final")
PLOT_MODES = ("curves", "runs")


@dataclass
class TablesConfig:
    mode: str = setting("validation", "validation: choose among candidates; tuning: every reward by the tuning "
                        "protocol; seeds: Table I over seeds; final: the tuned Table I with its fresh maps",
                        one_of(TABLE_MODES))
    inputs: List[str] = setting(REQUIRED, "trials.csv files (joined), e.g. inputs=[a.csv,b.csv] or "
                                "'inputs=[dir/*.csv]' (a pattern: its files, sorted)")
    out: str = setting(REQUIRED, "the folder NAME.json, NAME.md (seeds, final: also NAME.png, NAME_trials.csv) go into")
    name: Optional[str] = setting(None, "the files' name; null: the mode's (validation, tuning, table1_seeds, table1)")
    candidates: Optional[List[str]] = setting(None, "validation: LABEL:GROUP or GROUP items in table order, runs "
                                              "named <group>_s<seed>, e.g. [default:in24x32,literal]")
    seeds: Optional[List[int]] = setting(None, "validation: the seeds compared; null: every seed in the files")
    tie: float = setting(0.05, "validation: scores within this fraction of the best tie (TD decides)",
                         Check(lambda v: isinstance(v, (int, float)) and v >= 0, ">= 0"))
    partial: bool = setting(False, "tuning: the candidates flown so far, no winner")
    proposed: str = setting("proposed", "seeds, final: the group of the proposed reward's runs (<group>_s<seed>)")
    baseline: str = setting("baseline", "seeds, final: the group of the baseline reward's runs")
    rows: List[str] = setting([], "seeds, final: further ROW:GROUP rows, each with its ratios to the baseline, "
                              "e.g. [literal:literal]")
    maps: Optional[List[str]] = setting(None, "seeds: the maps kept; null: every map in the files")
    tuning_block: Optional[str] = setting(None, "final: a JSON file with the 'tuning' and 'winner' blocks "
                                          "(tables.py mode=tuning's tuning.json)")
    bootstrap_samples: int = setting(10000, "seeds, final: bootstrap resamples of the ratios' intervals", at_least(1))
    bootstrap_seed: int = setting(0, "seeds, final: the bootstrap's seed")


@dataclass
class PlotsConfig:
    mode: str = setting("curves", "curves: validation score over seeds against frames and time; runs: the training "
                        "logs of run folders", one_of(PLOT_MODES))
    inputs: List[str] = setting(REQUIRED, "curves: trials.csv files of snapshot flights; runs: run folders "
                                "(runs/<name>) with logs/scalars/*.csv; a pattern: its matches, sorted")
    out: Optional[str] = setting(None, "the picture (PNG; curves: the figures beside it as .json); null: "
                                 "runs/plots/<mode>.png")
    groups: Optional[List[str]] = setting(None, "curves: the groups drawn (runs named <group>[_f<frames>]_s<seed>)")
    logs: Optional[str] = setting(None, "curves: a folder of <run>/frames_per_s.csv for the time axis")
    final_frames: int = setting(150000, "curves: frames of a run's final checkpoint", at_least(1))
    title: str = setting("", "curves: the figure's title")
    labels: Optional[List[str]] = setting(None, "runs: a legend label per run; null: reward and seed")


@dataclass
class PicturesConfig:
    out: str = setting("runs/pictures", "the folder the pictures go to (docs/images: the committed pictures)")


EXPORT_MODES = ("export", "describe", "rehash")


@dataclass
class ExportPolicyConfig:
    mode: str = setting("export", "export: a training checkpoint -> a slim policy file; describe: print what a file "
                        "holds, write nothing; rehash: copy a file written before policy files carried a content "
                        "hash, every key kept, with one (only a file you trust)", one_of(EXPORT_MODES))
    src: str = setting(REQUIRED, "the checkpoint (export) or policy file (describe, rehash) read")
    dst: Optional[str] = setting(None, "the policy file written; null only with mode=describe")
    note: str = setting("", "export: a note the policy file carries")


# null or a mapping: typed Any, since OmegaConf cannot set a null Optional[Dict] to a mapping from the command
# line (OmegaConf.update with merge, as Hydra does: an AttributeError); the check gives the type
_ANY_MAP = Any
BACKENDS = ("local", "ray")
RECORD_KEYS = ("dir", "trials")
MAX_TRIALS = 100_000


def _record(key, value):
    """``{dir, trials}``: ``trials`` first trials recorded into ``dir`` (a folder when trials > 0)."""
    if not isinstance(value, dict):
        return f"{key} must be a mapping {{dir: DIR, trials: N}}, got {short(value)}"
    unknown = sorted(set(value) - set(RECORD_KEYS))
    if unknown:
        return f"{key}.{unknown[0]} is not a key of {key} (its keys: {', '.join(RECORD_KEYS)})"
    try:
        n = check_number(f"{key}.trials", value.get("trials", 0), low=0, high=MAX_TRIALS, integer=True)
    except ConfigError as err:
        return str(err)
    folder = value.get("dir")
    if n and not (isinstance(folder, str) and folder.strip()):
        return (f"{key}.dir={folder!r}: {key}.trials={n} needs the folder the recordings go to (a non-empty "
                "path)")
    return None


def _generalisation(key, value):
    """null, or ``{seeds: [...], trials: N}``: procedural maps of those seeds, N trials each."""
    if value is None:
        return None
    shape = f"{key} must be null or {{seeds: [SEED, ...], trials: N}}"
    if not isinstance(value, dict) or set(value) != {"seeds", "trials"}:
        return f"{shape}, got {short(value)}"
    seeds = value["seeds"]
    if not isinstance(seeds, list) or not all(isinstance(g, int) and not isinstance(g, bool) for g in seeds):
        return f"{key}.seeds must be a list of seeds, got {short(seeds)}"
    try:
        check_number(f"{key}.trials", value["trials"], low=1, high=MAX_TRIALS, integer=True)
    except ConfigError as err:
        return str(err)
    return None


def _mapping_or_null(words: str) -> Explained:
    def explain(key, value):
        if value is None or isinstance(value, dict):
            return None
        return f"{key} must be null or a mapping {words}, got {short(value)}"

    return Explained(explain, f"null or a mapping {words}")


def _methods(key, value):
    if not isinstance(value, dict) or not value:
        return f"{key} must name at least one method (name: policy file or null), got {short(value)}"
    bad = [m for m, path in value.items() if path is not None and not (isinstance(path, str) and path.strip())]
    if bad:
        return f"{key}.{bad[0]} must be a policy file or null (the random policy), got {short(value[bad[0]])}"
    return None


def _maps(key, value):
    if not isinstance(value, list) or not value or not all(isinstance(m, str) and m.strip() for m in value):
        return f"{key} must be a non-empty list of map names, got {short(value)}"
    return None


@dataclass
class EvalConfig:
    """recipes/evaluate.py's settings (recipes/config/evaluate.yaml and the configs that extend it).

    Each key's rule is its check here; the rules across keys (``seed_table``'s rows against ``methods``,
    ``role`` against the maps, output folders inside docs/) are ``recipes/evaluate.py``'s ``check_config``
    and :func:`vertinav.eval.report.check_outputs`."""
    quick: bool = setting(False, "a quick look: trials=2, generalisation.trials=2, flight_time_cap=60 and "
                          "record.trials=0, each where the command line does not set it")
    role: str = setting(REQUIRED, "test: any map; validation: refuses test maps, the training maze and "
                        "generalisation maps", one_of(ROLES))
    seed: int = setting(REQUIRED, "seed of the start poses and perturbations", number(0, 2**32 - 1, integer=True))
    trials: int = setting(REQUIRED, "trials per map and method", number(1, MAX_TRIALS, integer=True))
    maps: List[str] = setting(REQUIRED, "the maps flown: names, procedural:<seed> or map files, e.g. "
                              "maps=[map_a,procedural:80001]", Explained(_maps, "a non-empty list"))
    flight_time_cap: float = setting(REQUIRED, "simulated flight a trial may last",
                                     number(0.0, 1_000_000, low_open=True, unit="s"))
    start_noise: Dict[str, Any] = setting(REQUIRED, "trial-to-trial perturbation of the start poses {xy, z, yaw_deg}")
    methods: Dict[str, Any] = setting(REQUIRED, "name: policy file or null (the random policy); "
                                      "+methods.NAME=FILE adds one", Explained(_methods, "at least one method"))
    generalisation: _ANY_MAP = setting(None, "procedural maps never trained on, flown after maps; "
                                       "generalisation=null: none", Explained(_generalisation,
                                                                              "null or {seeds: [...], trials: N}"))
    out_dir: str = setting(REQUIRED, "where the tables, trials.csv and pictures go", rule="not inside docs/ "
                           "(but for --config-name table1 / table1_seeds, as they stand)")
    record: Dict[str, Any] = setting(REQUIRED, "MCAP recordings of the first trials of each agent and map",
                                     Explained(_record, "{dir: DIR, trials: N >= 0}; a DIR when N > 0"))
    epsilon: float = setting(REQUIRED, "agents act epsilon-greedy (0: greedy)", number(0.0, 1.0))
    depth_noise: _ANY_MAP = setting(None, "DepthNoise arguments: fly on estimator-like depth; null: none",
                                    _mapping_or_null("of DepthNoise's arguments"))
    disturbance: _ANY_MAP = setting(None, "in-flight air disturbance; null: none",
                                    _mapping_or_null("{force_std, time_constant}"))
    threads: int = setting(REQUIRED, "torch threads when jobs = 1", number(1, 256, integer=True))
    jobs: int = setting(REQUIRED, "(map, method) jobs flown in parallel processes", number(1, 256, integer=True))
    seed_table: _ANY_MAP = setting(None, "Table I over seeds of the methods named <group>_s<seed>; null: none",
                                   _mapping_or_null("{name, groups: {ROW: GROUP}, out_dir}, rows baseline and "
                                                    "proposed at least"))
    backend: str = setting(REQUIRED, "local: processes of this machine; ray: each job a Ray task", one_of(BACKENDS))


@dataclass
class ReplayConfig:
    """recipes/replay.py's settings (recipes/config/replay.yaml)."""
    recording: str = setting(REQUIRED, "an MCAP flight recording (vertinav.deploy.recording)")
    checkpoint: str = setting(REQUIRED, "the policy replayed: a recipe checkpoint or a policy file")
    out: Optional[str] = setting(None, "the folder commands.csv and commands.png go to; null: <recording "
                                 "stem>_replay beside the recording")
    frame_timeout: Optional[float] = setting(None, "PolicyRunner's frame_timeout; null: the recording's, else 0.5 s",
                                             number(0.0, low_open=True, unit="s", allow_none=True))
    max_faults: int = setting(5, "PolicyRunner's max_faults: faults in a row before it lands",
                              number(1, integer=True))
    watchdog_hz: float = setting(10.0, "rate of the simulated watchdog between frames (0: none)",
                                 number(0.0, unit="Hz"))
    every_frame: bool = setting(False, "feed every frame (no thinning to the policy's control period)")
    depth_model: Optional[str] = setting(None, "an ONNX depth model for recordings of RGB frames only "
                                         "(vertinav.deploy.depth_estimation)")
    depth_scale: float = setting(1.0, "the depth model's scale", number())
    depth_shift: float = setting(0.0, "the depth model's shift", number())
    plot: bool = setting(True, "draw commands.png")


TRIAL_METRICS = ("travel_distance", "flight_time", "net_progress", "bars_crossed")  # the columns a sweep compares


@dataclass
class SweepRay:
    num_cpus: Optional[int] = setting(REQUIRED, "CPUs a local Ray may use; null: all",
                                      number(1, integer=True, allow_none=True))
    include_dashboard: bool = setting(REQUIRED, "start Ray's dashboard")
    worker_niceness: Optional[int] = setting(REQUIRED, "niceness of a local Ray's workers; null: Ray's own",
                                             number(-20, 19, integer=True, allow_none=True))


@dataclass
class SweepResources:
    num_cpus: float = setting(REQUIRED, "Ray CPUs of each training run", above(0, finite=True))
    num_gpus: float = setting(REQUIRED, "Ray GPUs of each training run", number(0.0))
    threads: int = setting(REQUIRED, "torch threads of each run (the training recipe's threads key)",
                           number(1, 256, integer=True))
    eval_num_cpus: float = setting(REQUIRED, "Ray CPUs of each (run, map) evaluation job", above(0, finite=True))


@dataclass
class SweepCompare:
    metric: str = setting(REQUIRED, "the trials.csv column compared", rule=one_of(TRIAL_METRICS).rule)
    pair: Optional[List[str]] = setting(REQUIRED, "[A, B]: the groups whose ratio of seed means is reported; "
                                        "null: the grid's first two", rule="null or two of the groups")
    bootstrap_samples: int = setting(REQUIRED, "bootstrap resamples of the ratio's interval", at_least(1))
    bootstrap_seed: int = setting(REQUIRED, "the bootstrap's seed")


@dataclass
class SweepConfig:
    """recipes/sweep.py's settings (recipes/config/sweep.yaml, which holds their values); ``recipe`` names the
    training config and ``train`` holds its overrides, typed by the training schema."""
    recipe: str = setting(REQUIRED, "the training config every run trains (recipes/config or recipe_dir: d3qn, "
                          "baseline, smoke, ...); a grid key recipe picks one per point",
                          rule="a training recipe (`python recipes/d3qn.py --help` lists them)")
    recipe_dir: Optional[str] = setting(REQUIRED, "a folder of more training configs, as d3qn.py's --config-dir "
                                        "(e.g. studies/config); null: recipes/config only")
    train: List[str] = setting(REQUIRED, "overrides of the training recipe given to every run, each a quoted "
                               "KEY=VALUE string: 'train=[\"optim.lr=1e-4\",\"env.image.size=[12,16]\"]'",
                               rule="keys of the training schema; not seed, name, run_dir or threads")
    seeds: List[int] = setting(REQUIRED, "the seeds every grid point trains", rule="at least one, each an "
                               "integer >= 0, none twice")
    grid: Any = setting(REQUIRED, "{KEY: [values]}: one group per point (KEY recipe: the training config); "
                        "null: one group", rule="null or a mapping of non-empty lists")
    sweep_dir: Optional[str] = setting(REQUIRED, "the runs' folder (<group>_s<seed> each); null: "
                                       "runs/sweep_<recipe>")
    table_name: str = setting(REQUIRED, "the table's file names in sweep_dir (.md, .json, trials.csv)",
                              rule="letters, digits, '_', '.' and '-'")
    address: Optional[str] = setting(REQUIRED, "the Ray cluster joined; null: RAY_ADDRESS's, else a local Ray",
                                     rule="null or " + ADDRESS.rule)  # checked by vertinav.distributed.cluster
    ray: SweepRay = field(default_factory=SweepRay)
    resources: SweepResources = field(default_factory=SweepResources)
    eval_generalisation: bool = setting(REQUIRED, "also fly evaluation.generalisation's procedural maps")
    evaluation: Any = setting(REQUIRED, "each finished run's evaluation: evaluate.yaml's keys, typed by "
                              "EvalConfig (`python recipes/evaluate.py --help`), e.g. evaluation.trials=12")
    compare: SweepCompare = field(default_factory=SweepCompare)


register("evaluate", EvalConfig,
         "Table I: python recipes/evaluate.py [--config-name NAME] [KEY=VALUE ...]",
         ["--config-name: evaluate (default), validation, table1, table1_seeds (recipes/config).",
          "Hydra's override forms: +methods.NAME=FILE adds a method, '~methods' drops the list, generalisation=null.",
          "table1 and table1_seeds write the committed results in docs/ and take only jobs, threads, backend and",
          "record.* overrides.", ""])
register("replay", ReplayConfig,
         "Replay a flight recording through a policy: python recipes/replay.py recording=FILE checkpoint=FILE "
         "[KEY=VALUE ...]",
         ["Writes OUT/commands.csv (and commands.png); the last line printed is replay_commands=N agreement=F.", ""])
register("make_pictures", PicturesConfig,
         "Pictures for the README and docs: python recipes/make_pictures.py [out=DIR]")
register("export_policy", ExportPolicyConfig,
         "Policy files: python recipes/export_policy.py [mode=export|describe|rehash] src=FILE [dst=FILE] [note=TEXT]",
         ["The policy file (vertinav/policy.py) is what evaluation and deployment read.", ""])
register("tables", TablesConfig,
         "Tables from flown trials: python recipes/tables.py mode=MODE inputs=[TRIALS.csv,...] out=DIR [KEY=VALUE ...]",
         ["Modes: validation (vertinav/eval/validation_table.py; needs candidates), tuning (vertinav/eval/tuning.py),",
          "seeds (vertinav/eval/seed_table.py), final (seed_table.final_table; needs tuning_block).", ""])
register("plots", PlotsConfig,
         "Training plots: python recipes/plots.py mode=curves|runs inputs=[...] [KEY=VALUE ...]",
         ["curves: vertinav/eval/curves.py; runs: vertinav/eval/report.py (training_figure).", ""])
register("sweep", SweepConfig,
         "A grid of training runs, each evaluated, one table: python recipes/sweep.py [recipe=NAME] "
         "[recipe_dir=DIR] ['train=[\"KEY=VALUE\",...]'] [KEY=VALUE ...]",
         ["recipe names the training config (d3qn, baseline, smoke, ...); its overrides go in train, each quoted:",
          "'train=[\"optim.lr=1e-4\",\"network.geometry=patch4\"]' (their keys: `python recipes/d3qn.py --help`).",
          "The grid's keys are overrides of the recipe too: 'grid={optim.lr: [1e-4, 2.5e-4]}', 'grid={recipe: [d3qn, baseline]}'.",
          ""])
