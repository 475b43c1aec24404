"""Every tutorial runs, in its small mode, as the notebook `make notebooks` writes (executed by nbclient,
the way a student opens it); the figures each tutorial writes are shown in its notebook."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

TUTORIALS = sorted((Path(__file__).parents[2] / "tutorials").glob("t[0-9]_*.py"))


def test_there_are_six_tutorials():
    assert len(TUTORIALS) == 6


@pytest.mark.parametrize("script", TUTORIALS, ids=lambda p: p.stem)
def test_tutorial_runs_as_a_notebook_in_small_mode(script, executed):
    out, errors, _ = executed
    assert script.stem not in errors, errors.get(script.stem)
    nb = json.loads((out / f"{script.stem}.ipynb").read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert code[0]["metadata"]["tags"] == ["setup"]  # the hidden figure-display cell
    assert all(c.get("execution_count") for c in code), "every cell ran"
    images = [o for c in code for o in c.get("outputs", []) if "image/png" in o.get("data", {})]
    assert images, "a tutorial should show at least one figure"
    assert list((out / "figures" / script.stem[:2]).rglob("*.png")), "and write it"
    # how long it took (the fixture's seconds) is not asserted: a wall-clock limit fails on a busy machine


def test_tutorials_are_jupytext_percent_scripts():
    for script in TUTORIALS:
        text = script.read_text()
        assert text.startswith("# %% [markdown]") and text.count("# %%") >= 6, script.name
