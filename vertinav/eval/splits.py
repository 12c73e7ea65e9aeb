"""Which maps play which role: training, validation, test (Table I) and generalisation.

A choice -- a reward reading, a hyper-parameter, a snapshot of a run -- is made on the
*validation* maps and reported on the *test* maps, never made on the test maps. The roles:

* ``TRAINING_MAPS``: the maze the recipes train in (``env.sim.map``);
* ``VALIDATION_MAPS``: procedural maps (``vertinav.envs.procedural``, fixed seeds 80001-80003)
  that appear neither in training nor in the Table I protocol. The training recipe's periodic
  greedy evaluation (``logger.eval_map``) flies the first of them;
* ``TEST_MAPS``: maps A, B, C of Table I (§V-B), for the final table only;
* ``GENERALISATION_MAPS``: the procedural maps of the generalisation tables (seeds 90001-90003 of the
  committed pair's table, 95001-95003 of the seed-level Table I, docs/table1_protocol.md), also test data;
* ``FRESH_TEST_MAPS``: the fresh test maps of the tuned Table I (docs/table1_protocol.md), fixed by a rule
  before any flight (:func:`fresh_test_seeds`): the first three procedural seeds above 700000 whose map holds
  a low bar and a high bar. They are flown once, for the final table.

:func:`check_validation_maps` refuses a "validation" list that holds a test or training map;
:func:`check_role` applies it to an evaluation whose role is ``validation``.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["TRAINING_MAPS", "VALIDATION_MAPS", "TEST_MAPS", "GENERALISATION_MAPS", "FRESH_TEST_MAPS", "ROLES",
           "fresh_test_seeds", "check_validation_maps", "check_role"]

TRAINING_MAPS = ("train",)
VALIDATION_MAPS = ("procedural:80001", "procedural:80002", "procedural:80003")
TEST_MAPS = ("map_a", "map_b", "map_c")
GENERALISATION_MAPS = ("procedural:90001", "procedural:90002", "procedural:90003",
                       "procedural:95001", "procedural:95002", "procedural:95003")
FRESH_TEST_MAPS = ("procedural:700001", "procedural:700002", "procedural:700003")  # == fresh_test_seeds()
ROLES = ("test", "validation")  # of an evaluation: test flies any map; validation refuses test and training maps


def fresh_test_seeds(n: int = 3, above: int = 700000) -> list[int]:
    """The protocol's rule for fresh test maps: the first ``n`` seeds above ``above`` whose procedural map
    (:func:`vertinav.envs.procedural.generate_map` with its defaults) holds at least one low bar (climbed over)
    and one high bar (ducked under), and loads as a map."""
    from vertinav.envs.maps import load_map
    from vertinav.envs.procedural import HIGH_BAR, LOW_BAR, generate_map

    def holds(obstacles, bar):
        return any(o["type"] == "bar" and all(o.get(k) == v for k, v in bar.items()) for o in obstacles)

    seeds, seed = [], int(above)
    while len(seeds) < n:
        seed += 1
        obstacles = generate_map(seed)["obstacles"]
        if holds(obstacles, LOW_BAR) and holds(obstacles, HIGH_BAR):
            load_map(f"procedural:{seed}")  # a map that does not load is an error, not a skipped seed
            seeds.append(seed)
    return seeds


def check_validation_maps(maps: Iterable[str], allow_training: bool = False) -> tuple[str, ...]:
    """Return ``maps`` as a tuple; a test or generalisation map (or, unless allowed, the training maze) is an error."""
    maps = tuple(str(m) for m in maps)
    if not maps:
        raise ValueError("no validation maps given")
    test = sorted(set(maps) & set(TEST_MAPS + FRESH_TEST_MAPS))
    gen = sorted(set(maps) & set(GENERALISATION_MAPS))
    if test or gen:
        what = " and ".join(([f"{test} are test maps"] if test else []) +
                            ([f"{gen} are generalisation maps, test maps"] if gen else []))
        raise ValueError(f"validation maps {what} of the Table I protocol; "
                         f"use procedural maps such as {', '.join(VALIDATION_MAPS)}")
    train = sorted(set(maps) & set(TRAINING_MAPS))
    if train and not allow_training:
        raise ValueError(f"validation maps {train} are the training maze; validation maps are procedural maps "
                         f"that neither training nor the test protocol uses, e.g. {', '.join(VALIDATION_MAPS)}")
    return maps


def check_role(role: str, maps: Iterable[str]) -> tuple[str, ...]:
    """Every map an evaluation of ``role`` flies (its generalisation maps too) against the role's rule.

    ``test``: any map; ``validation``: :func:`check_validation_maps`. An unknown role is a ValueError.
    """
    if role not in ROLES:
        raise ValueError(f"role must be one of {', '.join(ROLES)}, got {role!r:.40}")
    maps = tuple(str(m) for m in maps)
    return check_validation_maps(maps) if role == "validation" else maps
