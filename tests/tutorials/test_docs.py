"""The documentation site builds with warnings as errors (`make docs`), fast, with every page; a broken link
or cross-reference fails it."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
sys.path.insert(0, str(ROOT / "tools"))

pytest.importorskip("mkdocs", reason="the docs extra (make setup installs it)")
pytest.importorskip("mkdocstrings")

import build_docs  # noqa: E402
from griffe_doctest import fence_doctests  # noqa: E402


def test_the_site_builds_strict_with_every_page(site):
    site, _ = site  # the build's seconds are not asserted: a wall-clock limit fails on a busy machine
    for page in ("index", "method", "experiments", "architecture", "formats", "benchmarks", "api/xfuzzy", "api/sim2d"):
        assert (site / f"{page}.html").is_file(), page
    assert "Deviations from the paper" in (site / "method.html").read_text()
    index = (site / "index.html").read_text()
    assert 'href="experiments.html"' in index, "the README's links to docs/ point at the site's pages"
    assert "bench_sim.py" in (site / "benchmarks.html").read_text()
    formats = (site / "formats.html").read_text()
    assert "weights.safetensors" in formats and "manifest.json" in formats
    api = (site / "api" / "xfuzzy.html").read_text()
    assert "write_model_card" in api and "load_bundle" in api
    for script in sorted((ROOT / "tutorials").glob("t[0-9]_*.py")):
        html = (site / "tutorials" / f"{script.stem}.html").read_text()
        assert "_show_new_figures" not in html, "the setup cell is hidden"
        assert "data:image/png;base64" in html, f"{script.stem}: the figures are on the page"
    assert (site / "search" / "search_index.json").is_file()


def test_a_broken_link_or_cross_reference_fails_the_build(tmp_path, caplog):
    from mkdocs.exceptions import Abort

    src = tmp_path / "src"
    src.mkdir()
    (src / "index.md").write_text("# Home\n\n[a missing page](nowhere.md), [an object][xfuzzy.no_such_thing]\n")
    build_docs.mkdocs(src, tmp_path / "ok", nav=[{"Home": "index.md"}], strict=False)  # builds, with warnings
    with pytest.raises(Abort):
        build_docs.mkdocs(src, tmp_path / "site", nav=[{"Home": "index.md"}])
    said = " ".join(r.getMessage() for r in caplog.records if r.levelname == "WARNING")
    assert "nowhere.md" in said and "xfuzzy.no_such_thing" in said


def test_doctests_in_docstrings_become_code_blocks():
    text = 'Summary.\n\n    >>> d["a"]["b"]\n    [1.0, 0.5]\n\nAfter.\n\n```\n>>> kept\n```\n'
    fenced = fence_doctests(text)
    assert '    ```pycon\n    >>> d["a"]["b"]\n    [1.0, 0.5]\n    ```\n' in fenced
    assert "```\n>>> kept\n```" in fenced
