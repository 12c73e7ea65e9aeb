"""Which maps play which role: training, validation, test (Table I) and generalisation.

A choice -- a reward reading, a hyper-parameter, a snapshot of a run -- is made on the
*validation* maps and reported on the *test* maps, never made on the test maps. The roles:

* ``TRAINING_MAPS``: the maze the recipes train in (``env.env.map``);
* ``VALIDATION_MAPS``: procedural maps (``vertinav.envs.procedural``, fixed seeds 80001-80003)
  that appear neither in training nor in the Table I protocol. The training recipe's periodic
  greedy evaluation (``logger.eval_map``) flies the first of them;
* ``TEST_MAPS``: maps A, B, C of Table I (§V-B), for the final table only;
* ``GENERALISATION_MAPS``: the procedural maps of the generalisation table (seeds 90001-90003),
  also test data.

:func:`check_validation_maps` refuses a "validation" list that holds a test or training map.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["TRAINING_MAPS", "VALIDATION_MAPS", "TEST_MAPS", "GENERALISATION_MAPS", "check_validation_maps"]

TRAINING_MAPS = ("train",)
VALIDATION_MAPS = ("procedural:80001", "procedural:80002", "procedural:80003")
TEST_MAPS = ("map_a", "map_b", "map_c")
GENERALISATION_MAPS = ("procedural:90001", "procedural:90002", "procedural:90003")


def check_validation_maps(maps: Iterable[str], allow_training: bool = False) -> tuple[str, ...]:
    """Return ``maps`` as a tuple; a test or generalisation map (or, unless allowed, the training maze) is an error."""
    maps = tuple(str(m) for m in maps)
    if not maps:
        raise ValueError("no validation maps given")
    test = sorted(set(maps) & set(TEST_MAPS + GENERALISATION_MAPS))
    if test:
        raise ValueError(f"validation maps {test} are test maps of the Table I protocol; "
                         f"use procedural maps such as {', '.join(VALIDATION_MAPS)}")
    train = sorted(set(maps) & set(TRAINING_MAPS))
    if train and not allow_training:
        raise ValueError(f"validation maps {train} are the training maze; validation maps are procedural maps "
                         f"that neither training nor the test protocol uses, e.g. {', '.join(VALIDATION_MAPS)}")
    return maps
