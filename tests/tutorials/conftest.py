"""The tutorials executed once per session as notebooks (tools/notebooks.py), for their test and the docs build."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
sys.path.insert(0, str(ROOT / "tools"))

import notebooks as nbtool  # noqa: E402


@pytest.fixture(scope="session")
def executed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str], dict[str, float]]:
    """(folder of the executed notebooks, {tutorial: error text} for the failed ones, {tutorial: seconds})."""
    pytest.importorskip("nbclient", reason="the docs extra (make setup installs it) runs the notebooks")
    from nbclient.exceptions import CellExecutionError

    out = tmp_path_factory.mktemp("notebooks")
    errors: dict[str, str] = {}
    seconds: dict[str, float] = {}
    for script in nbtool.tutorials():
        t0 = time.perf_counter()
        try:
            nbtool.execute(script, out, timeout=600)
        except CellExecutionError as e:
            errors[script.stem] = str(e)[-3000:]
        seconds[script.stem] = round(time.perf_counter() - t0, 1)
    return out, errors, seconds
