"""Make the repository's packages importable when pytest is run as ``pytest`` (not only as
``python -m pytest`` from the repository root, which puts the root on sys.path itself)."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
