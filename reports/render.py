"""Render an explanation report: a self-contained folder with ``index.html`` and its assets.

The report takes plain data (a dict of numbers, strings and lists, see :func:`render_report`) and
PNG files; it imports nothing from xfuzzy. Jinja2's autoescape is on, so every string that comes
from a file (world names, rule text, labels) is escaped; the timeline's data is embedded with
``tojson``, which escapes ``<``, ``>``, ``&`` and quotes, so no string can close the script element.
The folder is written to a temporary sibling and moved into place, so a failure leaves the previous
report intact. Nothing in the page loads from the network.
"""

from __future__ import annotations

import os
import shutil
import uuid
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


def render_report(data: Mapping[str, Any], assets: Mapping[str, str | Path | bytes], out: str | Path) -> Path:
    """Write ``out/index.html`` and ``out/assets/*`` atomically; return the path of index.html.

    Args:
        data: the report's content. Keys the template reads: ``title``, ``summary``, ``world``,
            ``cnn``, ``saliency``, ``faithfulness``, ``rules``, ``firing``, ``evaluation``,
            ``timeline`` (each may be None to leave its section out).
        assets: file name (relative to ``assets/``) -> a file to copy or the bytes to write.
        out: the report folder; replaced as a whole.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    html = render_html(data)
    tmp = out.with_name(f".{out.name}.tmp-{uuid.uuid4().hex}")
    (tmp / "assets").mkdir(parents=True)
    try:
        for name, src in assets.items():
            target = tmp / "assets" / name
            if target.resolve().parent != (tmp / "assets").resolve() and not str(target.resolve()).startswith(
                str((tmp / "assets").resolve())
            ):
                raise ValueError(f"asset name {name!r} leaves the assets folder")
            target.parent.mkdir(parents=True, exist_ok=True)
            if isinstance(src, bytes):
                target.write_bytes(src)
            else:
                shutil.copyfile(src, target)
        (tmp / "index.html").write_text(html, encoding="utf-8")
        old = out.with_name(f".{out.name}.old-{uuid.uuid4().hex}")
        if out.exists():
            os.replace(out, old)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out / "index.html"
