"""Turn each tutorial (``tutorials/t*.py``, jupytext percent scripts) into an executed notebook.

``make notebooks`` runs ``python tools/notebooks.py``: every tutorial becomes ``OUT/tN_*.ipynb`` with
its outputs and the figures it writes shown under the cell that wrote them (a first, hidden cell asks
IPython to display every new PNG of the tutorial's output folder after each cell). Small mode by
default (seconds per tutorial, as the tests run them); ``XFUZZY_NOTEBOOKS_FULL=1`` runs the tutorials
at their full sizes. The kernel starts in the repository root, so ``import sim2d`` and the tutorials'
``_common`` resolve from the working tree.

    python tools/notebooks.py [--out runs/notebooks] [--only t1 t3] [--timeout 900]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TUTORIALS = ROOT / "tutorials"
#: Tag of the setup cell: the docs site hides its input (mkdocs-jupyter ``remove_tag_config``).
SETUP_TAG = "setup"

SETUP = """\
# Setup for the notebook (not part of the tutorial): show each figure the tutorial writes.
import pathlib

from IPython import get_ipython
from IPython.display import Image, display

_figures_seen: dict = {}


def _show_new_figures(result=None):
    # the tutorial's own figures (tN/*.png, tN/*/*.png) and run comparisons, not every report asset
    out = pathlib.Path(__import__("os").environ.get("XFUZZY_TUTORIAL_OUT", "runs/tutorials"))
    for png in sorted(out.rglob("*.png")):
        parts = png.relative_to(out).parts
        if not (len(parts) <= 3 and "report" not in parts) and not png.name.startswith("compare_"):
            continue
        stamp = png.stat().st_mtime_ns
        if _figures_seen.get(png) != stamp:
            _figures_seen[png] = stamp
            display(Image(filename=str(png)))


get_ipython().events.register("post_run_cell", _show_new_figures)
"""


def tutorials(only: Sequence[str] = ()) -> list[Path]:
    """The tutorial scripts, in order (``only``: name prefixes such as ``t1``)."""
    found = sorted(TUTORIALS.glob("t[0-9]_*.py"))
    return [p for p in found if not only or any(p.stem.startswith(o) for o in only)]


def to_notebook(script: Path) -> object:
    """The tutorial as an unexecuted notebook with the figure-display cell first."""
    import jupytext
    import nbformat

    nb = jupytext.read(script)
    setup = nbformat.v4.new_code_cell(SETUP, metadata={"tags": [SETUP_TAG], "jupyter": {"source_hidden": True}})
    nb.cells.insert(0, setup)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata.pop("jupytext", None)
    return nb


def execute(script: Path, out: Path, *, full: bool = False, timeout: int = 900, figures: Path | None = None) -> Path:
    """Execute one tutorial as a notebook; write ``out/<stem>.ipynb`` and return its path.

    ``figures``: where the tutorial writes its figures and models (``XFUZZY_TUTORIAL_OUT``); default
    ``out/figures``. A failing cell raises :class:`nbclient.exceptions.CellExecutionError` (the notebook
    is still written, with the error in it).
    """
    import nbformat
    from nbclient import NotebookClient

    out.mkdir(parents=True, exist_ok=True)
    env = {
        "XFUZZY_TUTORIAL_SMALL": "0" if full else "1",
        "XFUZZY_TUTORIAL_OUT": str((figures or out / "figures").resolve()),
        "MPLBACKEND": "Agg",
        "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]),
    }
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # the kernel inherits this process's environment
    nb = to_notebook(script)
    target = out / f"{script.stem}.ipynb"
    try:
        client = NotebookClient(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}})
        client.execute()
    finally:
        nbformat.write(nb, target)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return target


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/notebooks", help="folder of the executed notebooks")
    ap.add_argument("--only", nargs="*", default=[], help="tutorials whose names start so (t1 t3 ...)")
    ap.add_argument("--timeout", type=int, default=900, help="seconds per cell")
    args = ap.parse_args(argv)
    full = os.environ.get("XFUZZY_NOTEBOOKS_FULL", "0") not in ("", "0")
    out = Path(args.out)
    total = time.perf_counter()
    for script in tutorials(args.only):
        t0 = time.perf_counter()
        path = execute(script, out, full=full, timeout=args.timeout)
        print(f"{path} ({time.perf_counter() - t0:.1f} s, {'full' if full else 'small'} mode)", flush=True)
    print(f"executed in {time.perf_counter() - total:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
