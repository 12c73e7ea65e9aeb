"""Shared helpers of the studies' tests.

The studies are plain scripts in studies/ that import each other by module name
(``from scripted import fly``), as they do when run as ``python studies/NAME.py``:
studies/ goes first on the import path here, so the tests import them the same way.
"""

from __future__ import annotations

import sys
from pathlib import Path

STUDIES = Path(__file__).resolve().parents[1]
ROOT = STUDIES.parent
if str(STUDIES) not in sys.path:
    sys.path.insert(0, str(STUDIES))
