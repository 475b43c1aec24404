"""The tutorials executed once per session as notebooks (tools/notebooks.py), for their test and the docs build."""

from __future__ import annotations

import shutil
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


BROWSER_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run"]


@pytest.fixture(scope="session")
def chromium():
    """Debian's chromium driven by playwright (never a downloaded browser); skipped where absent."""
    exe = shutil.which("chromium")
    if exe is None:
        pytest.skip("Debian's chromium is not installed (make test installs it where apt-get works)")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=BROWSER_ARGS)
        yield b
        b.close()
