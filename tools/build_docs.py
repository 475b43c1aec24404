"""Build the documentation site (``make docs``): stage the pages, then ``mkdocs build --strict``.

Pages staged into ``runs/docs/src`` (the ``docs_dir`` of ``mkdocs.yml``):

- ``index.md``: the README (its ``docs/...`` links made relative to the site);
- ``method.md``, ``architecture.md`` and the figures of ``docs/``;
- ``tutorials/tN_*.ipynb``: the executed notebooks of ``tools/notebooks.py`` (``--notebooks FOLDER``,
  default ``runs/notebooks`` when it holds all of them), else the tutorials converted without outputs;
- ``formats.md``: the file formats, from the docstrings of the modules that write them;
- ``benchmarks.md``: ``benchmarks/README.md`` (what each benchmark measures, and the figures);
- ``api/*.md``: the API reference of every module, from its docstrings (mkdocstrings).

    python tools/build_docs.py [--notebooks runs/notebooks] [--no-strict]
"""

from __future__ import annotations

import argparse
import os
import pkgutil
import re
import shutil
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

from notebooks import to_notebook, tutorials  # noqa: E402

SRC = ROOT / "runs" / "docs" / "src"
SITE = ROOT / "runs" / "docs" / "site"

#: API pages: (page, packages whose modules it documents, or single modules).
API = {
    "sim2d": ["sim2d"],
    "xfuzzy": [
        "xfuzzy.bundle",
        "xfuzzy.fsio",
        "xfuzzy.progress",
        "xfuzzy.modelcard",
        "xfuzzy.cli",
        "xfuzzy.pipeline",
        "xfuzzy.explore",
    ],
    "xfuzzy.fuzzy": ["xfuzzy.fuzzy"],
    "xfuzzy.optim": ["xfuzzy.optim"],
    "xfuzzy.vision": ["xfuzzy.vision"],
    "xfuzzy.control": ["xfuzzy.control"],
    "xfuzzy.explain": ["xfuzzy.explain"],
    "reports": ["reports"],
}

#: The modules whose docstrings describe a file format, in the order of the formats page.
FORMATS = [
    ("World files", "sim2d.world"),
    ("Saved models (bundles): the tsk kind and the generic layout", "xfuzzy.bundle"),
    ("CNN bundles", "xfuzzy.vision.io"),
    ("Hybrid bundles", "xfuzzy.control.hybrid"),
    ("Camera data sets", "xfuzzy.vision.dataset"),
    ("Training folders (train-fnn)", "xfuzzy.control.train"),
    ("Evaluation folders (evaluate)", "xfuzzy.control.evaluate"),
    ("Model cards", "xfuzzy.modelcard"),
    ("Control surfaces (surface)", "xfuzzy.explain.surface"),
    ("A decision in words (why)", "xfuzzy.explain.why"),
]


def modules(name: str) -> list[str]:
    """``name`` and, for a package, every module below it (private ones and ``__main__`` left out)."""
    path = ROOT / Path(*name.split("."))
    if not path.is_dir():
        return [name] if path.with_suffix(".py").is_file() else []
    found = [name]
    for info in pkgutil.walk_packages([str(path)], prefix=f"{name}."):
        leaf = info.name.rsplit(".", 1)[-1]
        if not leaf.startswith("_"):
            found.append(info.name)
    return sorted(found, key=lambda m: (m.count("."), m))


def section(text: str, heading: str) -> str:
    """The README section under ``## heading`` (up to the next ``## ``), without the heading."""
    m = re.search(rf"^## {re.escape(heading)}\n(.*?)(?=^## |\Z)", text, flags=re.S | re.M)
    return m.group(1).strip() + "\n" if m else ""


def stage(notebooks: Path | None = None, src: Path = SRC) -> Path:
    """Write every page into ``src`` (emptied first); return it."""
    if src.exists():
        shutil.rmtree(src)
    src.mkdir(parents=True)
    docs = ROOT / "docs"
    for p in docs.rglob("*"):
        if p.is_file() and p.suffix in (".md", ".png", ".svg", ".jpg"):
            target = src / p.relative_to(docs)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(p, target)
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    (src / "index.md").write_text(re.sub(r"\]\(docs/", "](", readme), encoding="utf-8")
    if not (src / "architecture.md").exists():
        (src / "architecture.md").write_text(
            "# Architecture\n\nThe architecture map (`docs/architecture.md`) is not written yet; "
            "the README's Layout section lists the packages.\n",
            encoding="utf-8",
        )
    (src / "benchmarks.md").write_text(
        (ROOT / "benchmarks" / "README.md").read_text(encoding="utf-8"), encoding="utf-8"
    )
    lines = [
        "# File formats",
        "",
        "Everything xfuzzy writes is data: JSON, safetensors, PNG and HTML, never pickle. Each format is "
        "described where it is written; those descriptions follow.",
        "",
    ]
    for title, mod in FORMATS:
        lines += [f"## {title}", "", f"::: {mod}", "    options:", "      members: false"]
        lines += ["      show_root_heading: false", ""]
    (src / "formats.md").write_text("\n".join(lines), encoding="utf-8")
    (src / "api").mkdir()
    for page, names in API.items():
        mods = [m for n in names for m in modules(n)]
        body = [f"# {page}", ""]
        for m in mods:
            body += [f"::: {m}", "    options:", "      show_submodules: false", ""]
        (src / "api" / f"{page}.md").write_text("\n".join(body), encoding="utf-8")
    (src / "tutorials").mkdir()
    import nbformat

    for script in tutorials():
        executed = notebooks / f"{script.stem}.ipynb" if notebooks else None
        if executed is not None and executed.is_file():
            shutil.copy2(executed, src / "tutorials" / executed.name)
        else:
            nbformat.write(to_notebook(script), src / "tutorials" / f"{script.stem}.ipynb")
    return src


def mkdocs(src: Path = SRC, site: Path = SITE, *, strict: bool = True, **overrides: Any) -> Path:
    """Build the staged pages in ``src`` into ``site`` with mkdocs.yml; return the site's index.html.

    With ``strict`` a warning (a broken link or cross-reference, a nav entry without its page, a docstring
    mkdocstrings cannot read) fails the build: ``mkdocs.exceptions.Abort``. ``overrides``: mkdocs.yml
    settings to replace (``nav=...``).
    """
    os.environ.setdefault("NO_MKDOCS_2_WARNING", "1")
    from mkdocs.commands.build import build as mkdocs_build
    from mkdocs.config import load_config

    config = load_config(str(ROOT / "mkdocs.yml"), docs_dir=str(src), site_dir=str(site), strict=strict, **overrides)
    config.plugins.on_startup(command="build", dirty=False)
    try:
        mkdocs_build(config)
    finally:
        config.plugins.on_shutdown()
    return site / "index.html"


def build(notebooks: Path | None = None, *, src: Path = SRC, site: Path = SITE, strict: bool = True) -> Path:
    """Stage the pages into ``src`` (:func:`stage`) and build the site into ``site`` (:func:`mkdocs`)."""
    stage(notebooks, src)
    return mkdocs(src, site, strict=strict)


def main() -> int:
    import logging

    from mkdocs.exceptions import Abort

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("traitlets").setLevel(logging.ERROR)  # nbconvert's notes on images without alt text

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--notebooks", default="runs/notebooks", help="folder of the executed notebooks")
    ap.add_argument("--src", default=str(SRC), help="where the pages are staged (emptied first)")
    ap.add_argument("--site", default=str(SITE), help="where the site is built")
    ap.add_argument("--no-strict", action="store_true", help="do not fail on warnings")
    args = ap.parse_args()
    nb = Path(args.notebooks)
    if not all((nb / f"{s.stem}.ipynb").is_file() for s in tutorials()):
        print(f"{nb}: not every tutorial is executed there (make notebooks); the pages show no outputs")
    t0 = time.perf_counter()
    try:
        index = build(nb, src=Path(args.src), site=Path(args.site), strict=not args.no_strict)
    except Abort as e:
        print(f"docs: {e}", file=sys.stderr)
        return 1
    print(f"built {index} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
