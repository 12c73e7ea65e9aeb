"""The training recipe's error type, apart from the schema so that the builders raise it without importing it."""

from __future__ import annotations

from vertinav.checks import ConfigError as _ConfigBase


class ConfigError(_ConfigBase):
    """A setting of the training recipe is missing, of the wrong type or out of range; the message names it."""
