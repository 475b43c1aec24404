"""The tutorials executed once per session as notebooks (tools/notebooks.py), for their test and the docs build."""

from __future__ import annotations

import subprocess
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
    out = tmp_path_factory.mktemp("notebooks")
    errors: dict[str, str] = {}
    seconds: dict[str, float] = {}
    # each notebook in a fresh interpreter: nbclient leaves an asyncio loop behind in the process that runs
    # it, and playwright's sync API (the browser tests of this session) refuses to start inside one
    code = (
        "import sys; from pathlib import Path; sys.path.insert(0, 'tools'); import notebooks as nb; "
        "nb.execute(Path(sys.argv[1]), Path(sys.argv[2]), timeout=600)"
    )
    for script in nbtool.tutorials():
        t0 = time.perf_counter()
        res = subprocess.run(
            [sys.executable, "-c", code, str(script), str(out)], cwd=ROOT, capture_output=True, text=True, check=False
        )
        if res.returncode != 0:
            errors[script.stem] = (res.stderr or res.stdout)[-3000:]
        seconds[script.stem] = round(time.perf_counter() - t0, 1)
    return out, errors, seconds


@pytest.fixture(scope="session")
def site(executed, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, float]:
    """(the documentation site built strict from the executed notebooks, seconds the build took)."""
    pytest.importorskip("mkdocs", reason="the docs extra (make setup installs it)")
    pytest.importorskip("mkdocstrings")
    import build_docs

    notebooks, _, _ = executed
    root = tmp_path_factory.mktemp("docs")
    t0 = time.perf_counter()
    index = build_docs.build(notebooks, src=root / "src", site=root / "site")
    return index.parent, time.perf_counter() - t0
