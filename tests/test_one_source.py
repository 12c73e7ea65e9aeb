"""One home per setting: the training schema against the modules it configures, and no import circles.

The schema (``vertinav/training/config.py``) and the recipe (``recipes/config/d3qn.yaml``) configure the
network (``TSMQNetwork``), the loss (``make_d3qn_loss``), the depth transform (``DepthToImage``), the
env factory (``make_env``'s ``DEFAULT_PIPELINE``) and the collectors. A default or an allowed value
written in two places drifts apart; these tests fail when one does.
"""

from __future__ import annotations

import ast
import inspect
from dataclasses import fields, is_dataclass
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from vertinav.envs.factory import DEFAULT_PIPELINE
from vertinav.envs.transforms import DEPTH_MODES, MAX_DEPTH, MIN_DEPTH, DepthToImage
from vertinav.modules.q_network import ARCHS, GEOMETRIES, NORMS, SHIFTS, StackedFramesQNetwork, TSMQNetwork
from vertinav.objectives.d3qn import LOSS_FUNCTIONS, TARGET_UPDATES, make_d3qn_loss
from vertinav.objectives.direct import LOSS_IMPLS
from vertinav.training import config
from vertinav.training.collectors import BACKENDS, RAY_DEFAULTS, RAY_RULES

ROOT = Path(__file__).resolve().parents[1]

# schema key -> the allowed values as the module that acts on them defines them
OWNED_CHOICES = {
    "env.image.mode": DEPTH_MODES,
    "network.arch": ARCHS,
    "network.shift": SHIFTS,
    "network.norm": NORMS,
    "network.geometry": tuple(GEOMETRIES),
    "loss.target_update": TARGET_UPDATES,
    "loss.loss_function": LOSS_FUNCTIONS,
    "loss.impl": LOSS_IMPLS,
    "collector.backend": BACKENDS,
}
# choices no other module of the library defines: TorchRL's logger names, which the schema alone lists
SCHEMA_CHOICES = {"logger.backend"}

# schema section -> the callables whose keyword arguments are that section's keys
CONFIGURED = {
    "network": (TSMQNetwork, StackedFramesQNetwork),
    "loss": (make_d3qn_loss,),
    "env.image": (DepthToImage,),
}
# arguments whose library default is deliberately not the recipe's value, and why
NOT_THE_RECIPES = {
    # None: no resize, the camera's own size (the library's env flies any camera); the recipe resizes its
    # 36 x 48 camera to 24 x 32, and the network's default frame size is that (checked below)
    "env.image.size",
}


def _recipe(*overrides) -> dict:
    with initialize_config_dir(str(ROOT / "recipes" / "config"), version_base="1.3"):
        return OmegaConf.to_container(compose("d3qn", overrides=list(overrides)), resolve=True)


def _flat(tree: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in tree.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


# the keys a learner (recipes/config/learner/) sets: the network's input and convolutions, what computes the loss,
# where the drones step, and the learner's torch threads
LEARNER_KEYS = {"threads", "env.image.size", "network.geometry", "network.channels", "network.hidden", "loss.impl",
                "collector.prefetch"}


def test_every_learner_sets_the_same_keys_and_only_those():
    """A learner is one choice of the same keys: switching it changes nothing else of a recipe."""
    import yaml

    files = sorted((ROOT / "recipes" / "config" / "learner").glob("*.yaml"))
    assert [p.stem for p in files] == config.learners() and {"fast", "conv24"} <= set(config.learners())
    for path in files:
        assert path.read_text().startswith("# @package _global_"), path
        assert set(_flat(yaml.safe_load(path.read_text()))) == LEARNER_KEYS, path
    fast, conv24 = _flat(_recipe()), _flat(_recipe("learner=conv24"))
    assert {k for k in fast if fast[k] != conv24[k]} == LEARNER_KEYS


def _get(tree: dict, key: str):
    for part in key.split("."):
        tree = tree[part]
    return tree


def _defaults(fn) -> dict:
    return {name: p.default for name, p in inspect.signature(fn).parameters.items()
            if p.default is not inspect.Parameter.empty}


def _same(a, b) -> bool:
    """Equal values; a list equals a tuple of the same items, a bool only the same bool (not 0 or 1)."""
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    return a == b


def test_every_choice_of_the_schema_comes_from_the_module_that_owns_it():
    with_choices = {k for k, (_, meta) in config.schema_keys().items()
                    if meta.get("check") is not None and meta["check"].choices is not None}
    assert with_choices == set(OWNED_CHOICES) | SCHEMA_CHOICES
    for key, owned in OWNED_CHOICES.items():
        check = config.RULES[key]
        assert check.choices == tuple(owned), key
        for value in owned:  # the rule text of --help names every allowed value
            assert repr(value) in config.schema_keys()[key][1]["rule"], (key, value)
        assert not check("not-" + owned[0]), key


def test_the_schema_defaults_are_the_modules_defaults():
    """A key with a default of its own in the schema (``_opt``) has the default of the argument it sets."""
    own = config.schema_defaults()
    for section, callables in CONFIGURED.items():
        for fn in callables:
            for name, default in _defaults(fn).items():
                if f"{section}.{name}" in own:
                    assert _same(own[f"{section}.{name}"], default), (section, name, fn)
    for key, default in RAY_DEFAULTS.items():
        assert _same(own[f"collector.{key}"], default), key
    for key, rule in RAY_RULES.items():  # the Ray keys' ranges: the collectors' own checks, not copies
        assert config.RULES[f"collector.{key}"] is rule, key
    assert own["collector.backend"] == BACKENDS[0] and own["loss.impl"] == LOSS_IMPLS[0]


def test_the_recipe_is_the_modules_defaults():
    """The recipe sets what the library does by default: a module built without arguments is the recipe's, with
    the learner the schema defaults to (``conv24``: a checkpoint from before a learner key existed reads as it);
    the default learner sets its keys itself (test_every_learner_sets_the_same_keys_and_only_those)."""
    recipe = _recipe("learner=conv24")
    checked = []
    for section, callables in CONFIGURED.items():
        values = _get(recipe, section)
        for fn in callables:
            defaults = _defaults(fn)
            for name, value in values.items():
                if name in defaults and f"{section}.{name}" not in NOT_THE_RECIPES:
                    assert _same(value, defaults[name]), (section, name, fn, value, defaults[name])
                    checked.append(f"{section}.{name}")
    assert {"network.channels", "network.hidden", "network.shift", "network.norm", "loss.gamma", "loss.tau",
            "loss.target_update", "loss.hard_update_period", "loss.loss_function", "env.image.min_depth",
            "env.image.max_depth", "env.image.mode"} <= set(checked)
    # the network's frame size and stack are the image the recipe's pipeline makes
    net = _defaults(TSMQNetwork)
    assert [net["height"], net["width"]] == recipe["env"]["image"]["size"]
    assert net["frames"] == recipe["env"]["frames"] == DEFAULT_PIPELINE["frames"]
    assert _defaults(StackedFramesQNetwork)["frames"] == net["frames"]
    # the depth range has one default, the transform's, which the env factory takes
    assert (recipe["env"]["image"]["min_depth"], recipe["env"]["image"]["max_depth"]) == (MIN_DEPTH, MAX_DEPTH)
    image = DEFAULT_PIPELINE["image"]
    assert (image["min_depth"], image["max_depth"], image["mode"]) == (MIN_DEPTH, MAX_DEPTH,
                                                                      _defaults(DepthToImage)["mode"])


def test_the_schema_has_the_env_factorys_keys():
    """``env`` of the schema is ``make_env``'s config: the same keys, the image's too."""
    def names(cls):
        assert is_dataclass(cls)
        return {f.name for f in fields(cls)}

    assert names(config.EnvConfig) == set(DEFAULT_PIPELINE)
    assert names(config.ImageConfig) == set(DEFAULT_PIPELINE["image"])


# ------------------------------------------------------------------------------------- import circles
PACKAGE = ROOT / "vertinav"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST, module: str, is_package: bool, known: set[str], top_level_only: bool):
    """The library modules ``module`` imports: ``from a.b import c`` is ``a.b.c`` where that is a module, else
    ``a.b``; relative imports are resolved; ``if TYPE_CHECKING:`` blocks are left out (never run)."""
    out = set()

    def target(name: str) -> str | None:
        while name and name not in known:
            name = name.rpartition(".")[0]
        return name or None

    def visit(node, nested: bool):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                continue
            inner = nested or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if top_level_only and inner:
                continue
            if isinstance(child, ast.Import):
                out.update(t for t in (target(a.name) for a in child.names) if t)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = module if is_package else module.rpartition(".")[0]
                    for _ in range(child.level - 1):
                        base = base.rpartition(".")[0]
                    base = f"{base}.{child.module}" if child.module else base
                else:
                    base = child.module or ""
                for a in child.names:
                    t = target(f"{base}.{a.name}") or target(base)
                    if t:
                        out.add(t)
            visit(child, inner)

    visit(tree, False)
    out.discard(module)
    return out


def import_graph(top_level_only: bool = False) -> dict[str, set[str]]:
    files = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    known = set(files)
    return {name: _imports(ast.parse(path.read_text()), name, path.name == "__init__.py", known, top_level_only)
            for name, path in files.items()}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def strong(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return sorted(found)


def test_the_circle_finder_finds_a_circle():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": set()}) == []
    src = "from . import b\ndef f():\n    from .c import x\n"
    known = {"p", "p.a", "p.b", "p.c"}
    assert _imports(ast.parse(src), "p.a", False, known, False) == {"p.b", "p.c"}
    assert _imports(ast.parse(src), "p.a", False, known, True) == {"p.b"}


def test_no_import_circles_at_module_level():
    """What runs at import: no two modules of vertinav/ need each other loaded first."""
    assert circles(import_graph(top_level_only=True)) == []


def test_no_import_circles_counting_function_level_imports():
    """A circle closed by an import inside a function is still two modules that need each other (the
    import only runs later): the picture counts it too, so this test does."""
    assert circles(import_graph()) == []


# ------------------------------------------------------------------ one check, one constant, per setting
def _bad_depth_noise_values():
    return {"scale_error": 1.5, "edge_blur": 4, "edge_threshold": -1.0, "noise_std": float("nan"),
            "hole_prob": 2.0, "hole_value": -1.0, "seed": "x"}


def test_depth_noise_is_checked_by_the_transform_alone():
    """``make_env``'s ``depth_noise`` keys are DepthNoise's arguments, and each bad value is refused by
    DepthNoise itself, in the config's names: the factory holds no range of its own."""
    from vertinav.envs import factory
    from vertinav.envs.transforms import DepthNoise

    args = [k for k in inspect.signature(DepthNoise).parameters if k not in ("in_key", "where")]
    assert list(factory.DEPTH_NOISE_KEYS) == args
    assert set(_bad_depth_noise_values()) == set(args)
    assert not hasattr(factory, "check_depth_noise")
    where = "make_env.depth_noise"
    for key, bad in _bad_depth_noise_values().items():
        with pytest.raises(ValueError) as own:
            DepthNoise(**{key: bad}, where=where)
        with pytest.raises(ValueError) as built:
            factory.make_transforms({"depth_noise": {key: bad}})
        assert str(built.value) == str(own.value) and str(own.value).startswith(f"{where}.{key} "), key


def test_the_frame_stack_limit_has_one_home():
    """The schema's rule for ``env.frames``, the factory's and the policy file's are ``MAX_FRAMES``."""
    from vertinav.checks import number_rule
    from vertinav.envs.factory import MAX_FRAMES, make_transforms

    rule = config.RULES["env.frames"]
    assert rule.rule == number_rule(1, MAX_FRAMES)
    assert rule(1) and rule(MAX_FRAMES) and not rule(0) and not rule(MAX_FRAMES + 1)
    with pytest.raises(ValueError, match=rf"make_env\.frames must be {number_rule(1, MAX_FRAMES)}".replace("[", r"\[")):
        make_transforms({"frames": MAX_FRAMES + 1})
    load = next(n for n in ast.walk(ast.parse((ROOT / "vertinav" / "policy.py").read_text()))
                if isinstance(n, ast.FunctionDef) and n.name == "load_q_network")
    names = {n.id for n in ast.walk(load) if isinstance(n, ast.Name)}
    numbers = {n.value for n in ast.walk(load) if isinstance(n, ast.Constant) and type(n.value) is int}
    assert "MAX_FRAMES" in names and MAX_FRAMES not in numbers


# a depth limit that is a display choice, not the pipeline's range: the video's colour scale
DEPTH_DISPLAY = {("vertinav/eval/video.py", "write_trial_video")}


def test_the_depth_range_defaults_are_the_transforms_constants():
    """No module but ``vertinav/envs/transforms.py`` writes a number as the default of a ``min_depth`` /
    ``max_depth`` argument or of ``<config>.get("min_depth" | "max_depth", ...)``: they take MIN_DEPTH /
    MAX_DEPTH."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = str(path.relative_to(ROOT))
        if rel == "vertinav/envs/transforms.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and (rel, node.name) not in DEPTH_DISPLAY:
                a = node.args
                pos = a.posonlyargs + a.args
                pairs = list(zip(pos[len(pos) - len(a.defaults):], a.defaults))
                pairs += [(k, d) for k, d in zip(a.kwonlyargs, a.kw_defaults) if d is not None]
                found += [f"{rel}:{node.lineno} {arg.arg}={d.value}" for arg, d in pairs
                          if arg.arg in ("min_depth", "max_depth") and isinstance(d, ast.Constant)]
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get"
                    and len(node.args) == 2 and isinstance(node.args[0], ast.Constant)
                    and node.args[0].value in ("min_depth", "max_depth") and isinstance(node.args[1], ast.Constant)):
                found.append(f"{rel}:{node.lineno} get({node.args[0].value!r}, {node.args[1].value})")
    assert found == []
    from vertinav.deploy.depth_estimation import OnnxDepthEstimator

    est = _defaults(OnnxDepthEstimator)
    assert (est["min_depth"], est["max_depth"]) == (MIN_DEPTH, MAX_DEPTH)


# the depth range's rule (0 <= min_depth < max_depth <= MAX_DEPTH_LIMIT) is check_depth_range's alone
DEPTH_LIMITS = ("min_depth", "max_depth")
NUMBER_CHECKS = {"check_number", "_finite", "isfinite", "number", "interval", "above", "at_least"}


def _depth_limit(node) -> bool:
    """``min_depth``, ``x.max_depth``, ``x["min_depth"]`` or ``x.get("max_depth", ...)``."""
    if isinstance(node, ast.Name):
        return node.id in DEPTH_LIMITS
    if isinstance(node, ast.Attribute):
        return node.attr in DEPTH_LIMITS
    if isinstance(node, ast.Subscript):
        return isinstance(node.slice, ast.Constant) and node.slice.value in DEPTH_LIMITS
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get":
        return bool(node.args) and isinstance(node.args[0], ast.Constant) and node.args[0].value in DEPTH_LIMITS
    return False


def depth_range_copies(source: str, rel: str) -> list[str]:
    """Where ``source`` writes a rule of the depth range itself: a depth limit compared with a number or
    with the other limit, a number check given a depth limit, or the rule's words in a string."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            limits = sum(map(_depth_limit, operands))
            numbers = sum(isinstance(o, ast.Constant) and type(o.value) in (int, float) for o in operands)
            if limits >= 2 or (limits and numbers):
                found.append(f"{rel}:{node.lineno} compares a depth limit")
        elif isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
            if name in NUMBER_CHECKS and any(map(_depth_limit, [*node.args, *(k.value for k in node.keywords)])):
                found.append(f"{rel}:{node.lineno} {name}() of a depth limit")
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and \
                ("min_depth <" in node.value or "< max_depth" in node.value):
            found.append(f"{rel}:{node.lineno} the rule's words {node.value!r}")
    return found


def test_the_depth_range_finder_finds_copies():
    assert depth_range_copies("if not 0 < min_depth < max_depth:\n    raise ValueError('no')\n", "a.py")
    assert depth_range_copies("ok = cfg['min_depth'] < cfg['max_depth']\n", "a.py")
    assert depth_range_copies("ok = img.get('max_depth', 6.0) > 0\n", "a.py")
    assert depth_range_copies("lo = check_number('x', self.min_depth, low=0.0)\n", "a.py")
    assert depth_range_copies("msg = f'need min_depth < max_depth, got {lo}'\n", "a.py")
    assert depth_range_copies("valid = (frame >= self.min_depth).mean()\n", "a.py") == []
    assert depth_range_copies("lo, hi = check_depth_range('x', min_depth, max_depth)\n", "a.py") == []


def test_the_depth_range_rule_is_written_once():
    """Only ``vertinav/envs/transforms.py`` (``check_depth_range``) writes the rule of the depth range; every
    other module that takes one calls it."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = str(path.relative_to(ROOT))
        if rel != "vertinav/envs/transforms.py":
            found += depth_range_copies(path.read_text(), rel)
    assert found == []


def _range_error(where, lo, hi, **kw) -> str:
    from vertinav.envs.transforms import check_depth_range

    with pytest.raises(ValueError) as err:
        check_depth_range(where, lo, hi, **kw)
    return str(err.value)


BAD_DEPTH_RANGES = [(5.0, 2.0), (2.0, 2.0), (-1.0, 6.0), (0.1, float("nan")), (0.1, 2000.0), ("near", 6.0)]


@pytest.mark.parametrize("lo, hi", BAD_DEPTH_RANGES + [(0.0, 6.0)])
def test_the_depth_estimator_refuses_a_depth_range_by_the_one_rule(tmp_path, lo, hi):
    """OnnxDepthEstimator's range error is check_depth_range's (min_depth > 0 for an estimator)."""
    pytest.importorskip("onnxruntime")
    from vertinav.deploy.depth_estimation import OnnxDepthEstimator

    model = tmp_path / "any.onnx"
    model.write_bytes(b"not read before the range is checked")
    with pytest.raises(ValueError) as err:
        OnnxDepthEstimator(model, min_depth=lo, max_depth=hi)
    assert str(err.value) == _range_error("OnnxDepthEstimator", lo, hi, min_open=True)


@pytest.mark.parametrize("lo, hi", BAD_DEPTH_RANGES)
def test_a_recordings_depth_range_is_checked_by_the_one_rule(lo, hi):
    from vertinav.deploy.recording import RecordingError, check_metadata

    with pytest.raises(RecordingError) as err:
        check_metadata({"image": {"min_depth": lo, "max_depth": hi}}, "flight.mcap")
    assert _range_error("image", lo, hi) in str(err.value)
    assert check_metadata({"image": {"mode": "scale", "min_depth": 0.0, "max_depth": 6.0}}, "f") is not None


def test_the_schemas_depth_range_words_are_the_rules():
    from vertinav.envs.transforms import depth_range_rules

    keys = config.schema_keys()
    for name, words in depth_range_rules().items():
        assert keys[f"env.image.{name}"][1]["rule"] == words
