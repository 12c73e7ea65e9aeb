"""Small checks shared by the library's configs: one error type, value shortening, typed checks.

Every config of the library (the simulator's, the observation pipeline's, the training recipe's)
reports a bad value as a :class:`ConfigError` (a ``ValueError``) naming the key and the rule, and
quotes the value through :func:`short`, so that a message never repeats a whole bad value.
This module imports nothing of the library: every other module may import it.
"""

from __future__ import annotations

import math
import re
import reprlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Dict, List, get_args, get_origin

__all__ = ["Check", "ConfigError", "UnknownKeyError", "above", "at_least", "check_bool", "check_choice",
           "check_mapping", "check_number", "interval", "is_list", "is_mapping_type", "number_rule", "one_of",
           "optional", "override_value", "short", "type_name"]


class ConfigError(ValueError):
    """A config value is missing, of the wrong type or out of range; the message names the key."""


class UnknownKeyError(ConfigError, KeyError):
    """A config key that does not exist (also a ``KeyError``, as dict lookups raise)."""

    def __str__(self):  # KeyError quotes its message; this one reads as a sentence
        return str(self.args[0]) if self.args else ""


_short_repr = reprlib.Repr()
_short_repr.maxstring = _short_repr.maxother = _short_repr.maxlong = 40
_short_repr.maxlist = _short_repr.maxtuple = _short_repr.maxdict = 4
_short_repr.maxlevel = 2


def short(value: Any) -> str:
    """``repr`` of a value cut to a short prefix: an error message never quotes a whole bad value."""
    try:
        return _short_repr.repr(value)
    except ValueError:  # an int beyond Python's 4300-digit conversion limit
        return f"<an integer of more than {4300} digits>"


def is_list(value) -> bool:
    """A sequence that is not a string (a YAML list, a tuple, an OmegaConf ListConfig)."""
    return isinstance(value, Sequence) and not isinstance(value, (str, bytes))


def _bound(x) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def number_rule(low=None, high=None, low_open=False, high_open=False) -> str:
    """The interval of :func:`check_number` in words: ``in [0, 1]``, ``in (0, inf)``."""
    lo = "" if low is None else f"{'(' if low_open else '['}{_bound(low)}"
    hi = "" if high is None else f"{_bound(high)}{')' if high_open else ']'}"
    return f"in {lo or '(-inf'}, {hi or 'inf)'}"


def check_number(where: str, value, *, low=None, high=None, low_open=False, high_open=False, integer=False,
                 unit: str = ""):
    """``value`` as a float (or int), or ``ConfigError``: a finite number (no bool) within the bounds."""
    kind = "an integer" if integer else "a finite number"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (integer and not isinstance(value, int)):
        if integer and isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ConfigError(f"{where} must be {kind}, got {short(value)}")
    try:
        as_float = float(value)
    except OverflowError:
        as_float = math.inf
    if not math.isfinite(as_float):
        raise ConfigError(f"{where} must be {kind}, got {short(value)}")
    lo_ok = low is None or (as_float > low if low_open else as_float >= low)
    hi_ok = high is None or (as_float < high if high_open else as_float <= high)
    if not (lo_ok and hi_ok):
        rule = number_rule(low, high, low_open, high_open)
        raise ConfigError(f"{where} must be {rule}{' ' + unit if unit else ''}, got {short(value)}")
    return int(value) if integer else as_float


def check_choice(where: str, value, choices):
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(f"{where} must be one of {list(choices)}, got {short(value)}")
    return value


def check_bool(where: str, value):
    if not isinstance(value, bool):
        raise ConfigError(f"{where} must be true or false, got {short(value)}")
    return value


def check_mapping(where: str, value, known=None):
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where} must be a mapping, got {short(value)}")
    for key in value:
        if not isinstance(key, str):
            raise ConfigError(f"{where}: keys are strings, got {short(key)}")
        if known is not None and key not in known:
            raise UnknownKeyError(f"unknown config key '{where}.{short(key)[1:-1]}'; known keys: {sorted(known)}")
    return value


_PLAIN = re.compile(r"^[A-Za-z0-9_./+-]+$")


def override_value(value) -> str:
    """A Python value in Hydra's override grammar (``[a,b]``, ``{k:v}``, quoted strings)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        if _PLAIN.match(value) and value not in ("null", "true", "false"):
            return value
        return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(override_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ",".join(f"{k}:{override_value(v)}" for k, v in value.items()) + "}"
    raise ValueError(f"grid value {value!r}: not a number, string, list or mapping")


# ------------------------------------------------------------------ a rule with its words
class Check:
    """A rule of one setting: ``check(value)`` says whether it holds, ``check.rule`` says it in words.

    A schema field carries one (``_key(doc, check=...)`` in :mod:`vertinav.training.config`): the
    validation and the ``--help`` text both come from it, so the rule is written once.
    """

    def __init__(self, ok: Callable[[Any], bool], rule: str, choices: tuple | None = None):
        self.ok, self.rule, self.choices = ok, rule, choices

    def __call__(self, value) -> bool:
        try:
            return bool(self.ok(value))
        except (TypeError, ValueError):
            return False

    def __repr__(self) -> str:
        return f"Check({self.rule!r})"


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def one_of(choices, note: str = "") -> Check:
    """The value is one of ``choices`` (a tuple the owning module defines): ``'a', 'b' or 'c'``."""
    choices = tuple(choices)
    words = [repr(c) for c in choices]
    rule = words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]
    return Check(lambda v: isinstance(v, str) and v in choices, rule + (f" ({note})" if note else ""), choices)


def at_least(low) -> Check:
    """A number >= ``low``."""
    return Check(lambda v: _is_num(v) and v >= low, f">= {_bound(low)}")


def above(low, finite: bool = False) -> Check:
    """A number > ``low`` (and finite, when ``finite``)."""
    return Check(lambda v: _is_num(v) and v > low and (not finite or math.isfinite(v)),
                 f"> {_bound(low)}" + (" and finite" if finite else ""))


def interval(low, high, low_open=False, high_open=False) -> Check:
    """A number in the interval, in the words of :func:`number_rule` (``in (0, 1]``)."""
    def ok(v):
        return _is_num(v) and (v > low if low_open else v >= low) and (v < high if high_open else v <= high)

    return Check(ok, number_rule(low, high, low_open, high_open))


def optional(check: Check) -> Check:
    """``null`` or what ``check`` accepts."""
    return Check(lambda v: v is None or check(v), f"null or {check.rule}", check.choices)


# ------------------------------------------------------------------------- a schema field's type in words
def is_mapping_type(tp) -> bool:
    """Whether the type hint ``tp`` is a mapping (``Dict[...]``, ``Optional[Dict[...]]``)."""
    args = [a for a in get_args(tp) if a is not type(None)]
    return get_origin(tp) in (dict, Dict) or any(get_origin(a) in (dict, Dict) for a in args)


def type_name(tp) -> str:
    """``an integer``, ``a list of strings or null``, ``a mapping``: a schema field's type in the words of
    every recipe's ``--help`` and of its type errors."""
    one = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}
    many = {int: "integers", float: "numbers", bool: "booleans", str: "strings"}
    args = [a for a in get_args(tp) if a is not type(None)]
    optional = type(None) in get_args(tp)
    base = args[0] if optional and len(args) == 1 else tp
    if get_origin(base) in (list, List):
        text = f"a list of {many.get(get_args(base)[0], 'values')}"
    elif is_mapping_type(base):
        text = "a mapping"
    else:
        text = one.get(base, "a value" if base is Any else str(base))
    return text + (" or null" if optional else "")
