"""Map limits, the geometry maps share with the world, and :class:`MapError`.

Both the map parser (:mod:`.maps`) and the generator (:mod:`.procedural`) use them; they live here so
that the generator need not import the parser, which imports the generator. :mod:`.maps` re-exports
every name.
"""

from __future__ import annotations

import math
import re

# Limits on what a map may ask for (a map is data from anywhere: nothing unbounded).
MAX_FILE_BYTES = 1 << 20  # 1 MiB; the shipped maps are under 2 kB
MAX_LOOP_POINTS = 256
MAX_OBSTACLES = 1000
MAX_STARTS = 256
MAX_COORD = 1.0e4  # m, |x|, |y| of any point, |s| of any placement
MAX_SIZE = 100.0  # m, any one size: height, width, radius, length ...
MAX_NAME = 100  # characters of a map's name
MIN_SEGMENT = 0.01  # m, shortest corridor segment
SEED_LIMIT = 2**32  # procedural seeds: 0 <= seed < SEED_LIMIT
NAME_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]{0,63}")

# Geometry shared with the world builder (world.py) and the drone (quadrotor.py).
WALL_THICKNESS = 0.2  # m, corridor wall boxes
TOUCH = 1e-3  # m: shapes may touch (overlap up to 1 mm, rounding of the YAML numbers)
DRONE_HALF_HEIGHT = 0.045  # m, QuadrotorParams.body_size[2] (tests/test_maps.py pins it)
DRONE_RADIUS = math.hypot(0.165, 0.165)  # m, half-diagonal of the 0.33 m hull: its footprint at any yaw
BAR_CLEARANCE = 0.4  # m, the paper's vertical collision clearance (ProposedRewardConfig.vertical_clearance)
MIN_PASSAGE = 2 * DRONE_HALF_HEIGHT + 2 * BAR_CLEARANCE  # 0.89 m: hull plus the clearance above and below


class MapError(ValueError):
    """A map file or map dictionary is malformed."""
