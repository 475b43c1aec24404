"""Every tutorial runs, in its small mode, as a script (the way a reader runs it)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

TUTORIALS = sorted((Path(__file__).parents[2] / "tutorials").glob("t[0-9]_*.py"))


def test_there_are_six_tutorials():
    assert len(TUTORIALS) == 6


@pytest.mark.parametrize("script", TUTORIALS, ids=lambda p: p.stem)
def test_tutorial_runs_in_small_mode(script, tmp_path):
    env = {**os.environ, "XFUZZY_TUTORIAL_SMALL": "1", "XFUZZY_TUTORIAL_OUT": str(tmp_path), "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    figures = list(tmp_path.rglob("*.png"))
    assert figures, "a tutorial should leave at least one figure"


def test_tutorials_are_jupytext_percent_scripts():
    for script in TUTORIALS:
        text = script.read_text()
        assert text.startswith("# %% [markdown]") and text.count("# %%") >= 6, script.name
