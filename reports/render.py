"""Render an explanation report: a self-contained folder with ``index.html`` and its assets.

The report takes plain data (a dict of numbers, strings and lists, see :func:`render_report`) and
PNG files; it imports nothing from xfuzzy. Jinja2's autoescape is on, so every string that comes
from a file (world names, rule text, labels) is escaped; the timeline's data is embedded with
``tojson``, which escapes ``<``, ``>``, ``&`` and quotes, so no string can close the script element.
:func:`write_report` fills a folder it is given; the caller makes that a temporary one and swaps it into
place (``xfuzzy.fsio.atomic_folder``), so a failure leaves the previous report intact. Nothing in the
page loads from the network.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jinja2

TEMPLATES = Path(__file__).parent / "templates"


def _env() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATES),
        autoescape=jinja2.select_autoescape(["html", "j2"], default=True),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def render_html(data: Mapping[str, Any]) -> str:
    """The report page for ``data`` as an HTML string."""
    return _env().get_template("report.html.j2").render(**data)


def write_report(data: Mapping[str, Any], assets: Mapping[str, str | Path | bytes], folder: str | Path) -> Path:
    """Write ``folder/index.html`` and ``folder/assets/*`` into an existing, empty folder; return index.html.

    Args:
        data: the report's content. Keys the template reads: ``title``, ``summary``, ``world``,
            ``cnn``, ``saliency``, ``faithfulness``, ``rules``, ``surfaces``, ``firing``, ``evaluation``,
            ``timeline`` (each may be None to leave its section out).
        assets: file name (relative to ``assets/``) -> a file to copy or the bytes to write.
        folder: the report folder (a temporary one, swapped into place by the caller).
    """
    folder = Path(folder)
    html = render_html(data)
    (folder / "assets").mkdir(parents=True)
    root = (folder / "assets").resolve()
    for name, src in assets.items():
        target = folder / "assets" / name
        if target.resolve().parent != root and not str(target.resolve()).startswith(str(root)):
            raise ValueError(f"asset name {name!r} leaves the assets folder")
        target.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(src, bytes):
            target.write_bytes(src)
        else:
            shutil.copyfile(src, target)
    (folder / "index.html").write_text(html, encoding="utf-8")
    return folder / "index.html"
