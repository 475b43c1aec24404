"""Paste a seeds table (``xfuzzy demo --seeds ... --out DIR`` writes ``DIR/seeds.md``) into the README,
between its ``<!-- results:begin -->`` and ``<!-- results:end -->`` markers: the README's results are
made by the code, never typed.

    python tools/readme_results.py runs/seeds/seeds.md [--readme README.md]
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"


def paste(readme: str, table: str) -> str:
    """``readme`` with the text between the markers replaced by ``table``.

    >>> paste("a\\n<!-- results:begin -->\\nold\\n<!-- results:end -->\\nb", "new\\n")
    'a\\n<!-- results:begin -->\\nnew\\n<!-- results:end -->\\nb'
    """
    pattern = re.compile(re.escape(BEGIN) + r".*?" + re.escape(END), flags=re.S)
    if not pattern.search(readme):
        raise ValueError(f"the README has no {BEGIN} ... {END} block")
    return pattern.sub(lambda _: f"{BEGIN}\n{table.strip()}\n{END}", readme, count=1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("table", type=Path, help="the seeds table (seeds.md)")
    parser.add_argument("--readme", type=Path, default=Path(__file__).resolve().parents[1] / "README.md")
    args = parser.parse_args(argv)
    try:
        args.readme.write_text(paste(args.readme.read_text(encoding="utf-8"), args.table.read_text(encoding="utf-8")))
    except (OSError, ValueError) as e:
        print(f"readme_results: {e}", file=sys.stderr)
        return 2
    print(f"pasted {args.table} into {args.readme}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
