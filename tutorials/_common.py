"""Shared by the tutorials: the small mode switch and where figures go."""

from __future__ import annotations

import os
from pathlib import Path

#: Set XFUZZY_TUTORIAL_SMALL=1 to run every tutorial in seconds (the test suite does).
SMALL = os.environ.get("XFUZZY_TUTORIAL_SMALL", "0") not in ("", "0")
#: Figures and models of the tutorials (git-ignored).
OUT = Path(os.environ.get("XFUZZY_TUTORIAL_OUT", "runs/tutorials"))


def out_dir(name: str) -> Path:
    """The output folder of one tutorial (created)."""
    folder = OUT / name
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def size(small: int, full: int) -> int:
    """``small`` in small mode, else ``full``."""
    return small if SMALL else full
