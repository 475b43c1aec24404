"""Markdown text of the model cards: escaping, numbers, tables, and reading tables back."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Final
from urllib.parse import quote

from xfuzzy.fuzzy.names import LEFT_SECTORS

SECTORS: Final = LEFT_SECTORS


_BACKSLASH = re.compile(r"([\\`*_{}\[\]()#|])")


_ENTITIES: Final = {"&": "&amp;", "<": "&lt;", ">": "&gt;", "$": "&#36;", "~": "&#126;", '"': "&quot;"}


def md(value: Any) -> str:
    """``value`` as inline Markdown text: one line, HTML-escaped, Markdown punctuation backslash-escaped.

    Backslash escapes are the ones both CommonMark and Python-Markdown read; ``$`` (maths on some
    renderers) and ``~`` (strike-through) become HTML entities.
    """
    text = _BACKSLASH.sub(r"\\\1", " ".join(str(value).split()))
    return "".join(_ENTITIES.get(c, c) for c in text)


def _meta(model: Mapping[str, Any]) -> dict[str, Any]:
    """A model.json's metadata (empty when absent or not an object)."""
    m = model.get("metadata")
    return m if isinstance(m, dict) else {}


def _num(value: Any, fmt: str) -> str:
    """A number in ``fmt``, or "-" for a missing or non-finite value."""
    if value is None or isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return "-"
    if fmt.endswith("d") and not isinstance(value, int):
        return format(int(value), fmt) if float(value).is_integer() else format(value, "g")
    return format(value, fmt)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def _href(path: str) -> str:
    """A relative path as a link target: percent-encoded, so spaces, brackets or markup cannot end it."""
    return quote(path, safe="/.-_~")


def _unescape(cell: str) -> str:
    text = re.sub(r"\\(.)", r"\1", cell.strip())
    for k, v in _ENTITIES.items():
        text = text.replace(v, k)
    return text


def card_tables(text: str, section: str) -> list[list[dict[str, str]]]:
    """The Markdown tables under ``## section`` of a card, each a list of rows {header: unescaped cell}."""
    body = text.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0] if f"## {section}\n" in text else ""
    tables: list[list[dict[str, str]]] = []
    block: list[list[str]] = []
    for line in [*body.splitlines(), ""]:
        if line.startswith("| "):
            block.append(re.split(r"(?<!\\)\|", line.strip()[1:-1]))
        elif block:
            header = [_unescape(c) for c in block[0]]
            tables.append([dict(zip(header, (_unescape(c) for c in row), strict=True)) for row in block[2:]])
            block = []
    return tables
