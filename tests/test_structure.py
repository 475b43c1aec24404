"""The house rules that keep the packages readable: short files, short functions, layers pointing one way.

- No package file over 450 lines and no function over 60 lines (docstring and decorators included)
  in xfuzzy/, sim2d/ and reports/, unless a reason is written next to it: a ``# long: <why>`` comment
  on the line above the function (above its decorators), or in the file's first lines for a file.
- reports/ presents plain data and imports nothing from xfuzzy; sim2d imports neither.
- Only the command line (the package xfuzzy/cli/) imports the command line.
- xfuzzy/ holds at most four modules of its own; the rest lives in subpackages.
- A curated package (control, fuzzy, optim, pipeline, vision) names its API once (``_EXPORTS``, read by
  ``xfuzzy.lazy_exports``), imports nothing heavy until a name is used, and each of its names has one
  route: the package, or the module that defines it (``from xfuzzy.optim import PSOConfig``).

A reason says why the length is the design (a signature and docstring that give each of many
parameters a line, one table of cases read top to bottom), not that nobody split it yet.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("xfuzzy", "sim2d", "reports")
MAX_FILE_LINES = 450
MAX_FUNCTION_LINES = 60
#: The marker of a written reason, and the fewest words a reason takes.
REASON = "# long:"
REASON_WORDS = 6


def _sources() -> list[Path]:
    return sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py"))


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def _reason(line: str) -> bool:
    text = line.strip()
    return text.startswith(REASON) and len(text[len(REASON) :].split()) >= REASON_WORDS


def function_lengths(path: Path) -> dict[str, tuple[int, bool]]:
    """Lines of every function and method of a file (decorators and docstring included), by qualified
    name, and whether a reason for its length is written on the line above it."""
    lines = path.read_text(encoding="utf-8").splitlines()
    out: dict[str, tuple[int, bool]] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                start = min([child.lineno, *(d.lineno for d in child.decorator_list)])
                reasoned = start >= 2 and _reason(lines[start - 2])
                out[prefix + child.name] = ((child.end_lineno or child.lineno) - start + 1, reasoned)
                visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")

    visit(ast.parse("\n".join(lines)), "")
    return out


def long_files() -> dict[str, int]:
    """Files over the limit without a reason in their first 40 lines."""
    out = {}
    for p in _sources():
        lines = p.read_text(encoding="utf-8").splitlines()
        if len(lines) > MAX_FILE_LINES and not any(_reason(line) for line in lines[:40]):
            out[_rel(p)] = len(lines)
    return out


def long_functions() -> dict[str, int]:
    """Functions over the limit without a reason above them."""
    return {
        f"{_rel(p)}:{name}": n
        for p in _sources()
        for name, (n, reasoned) in function_lengths(p).items()
        if n > MAX_FUNCTION_LINES and not reasoned
    }


def test_no_long_file_without_a_reason():
    found = long_files()
    assert not found, f"files over {MAX_FILE_LINES} lines (split them by concept, or write why: {REASON} ...): {found}"


def test_no_long_function_without_a_reason():
    found = long_functions()
    assert not found, f"functions over {MAX_FUNCTION_LINES} lines (split them, or write why: {REASON} ...): {found}"


def test_a_reason_is_read_only_where_it_is_written(tmp_path):
    """The marker counts on the line right above a function, with a reason of some words, and nowhere else."""
    body = "".join(f"    x{i} = {i}\n" for i in range(70))
    src = f"# long: the table of cases reads top to bottom\ndef a():\n{body}\n# long: short\ndef b():\n{body}"
    src += f"\n# long: a reason two lines up is not next to it\n\ndef c():\n{body}"
    (tmp_path / "m.py").write_text(src)
    found = function_lengths(tmp_path / "m.py")
    assert {k: v[1] for k, v in found.items()} == {"a": True, "b": False, "c": False}
    assert all(n == 71 for n, _ in found.values())


def _imported_modules(path: Path) -> set[str]:
    """Every absolute module a file imports (at the top or inside a function)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found |= {node.module, *(f"{node.module}.{alias.name}" for alias in node.names)}  # a module or a name
    return found


def _imported_packages(path: Path) -> set[str]:
    return {module.split(".")[0] for module in _imported_modules(path)}


@pytest.mark.parametrize("package, forbidden", [("reports", {"xfuzzy"}), ("sim2d", {"xfuzzy", "reports"})])
def test_layers_point_one_way(package, forbidden):
    bad = {_rel(p): sorted(_imported_packages(p) & forbidden) for p in (ROOT / package).rglob("*.py")}
    assert not {k: v for k, v in bad.items() if v}, f"{package} must not import {sorted(forbidden)}"


def _is_cli(module: str) -> bool:
    parts = module.split(".")
    return parts[0] == "xfuzzy" and len(parts) > 1 and parts[1] == "cli"


def test_only_the_cli_imports_the_cli():
    """The library never imports the command line (the package xfuzzy/cli/): loaders and helpers that the
    library needs live in the library."""
    cli = set((ROOT / "xfuzzy" / "cli").rglob("*.py"))
    bad = {_rel(p): sorted(m for m in _imported_modules(p) if _is_cli(m)) for p in _sources() if p not in cli}
    assert not {k: v for k, v in bad.items() if v}, "only the CLI imports xfuzzy.cli"


#: At most this many modules directly in xfuzzy/ (the rest lives in subpackages, one concept each).
MAX_TOP_LEVEL_MODULES = 4


def test_xfuzzy_has_at_most_four_top_level_modules():
    top = sorted(p.name for p in (ROOT / "xfuzzy").glob("*.py"))
    assert len(top) <= MAX_TOP_LEVEL_MODULES, f"xfuzzy/ holds {top}: move modules into a subpackage"


#: The packages whose public names are listed once, in their ``_EXPORTS`` (``xfuzzy.lazy_exports``).
CURATED = ("xfuzzy.control", "xfuzzy.fuzzy", "xfuzzy.optim", "xfuzzy.pipeline", "xfuzzy.vision")


def _typed_imports(package: str) -> set[tuple[str, str]]:
    """(module, name) of every import under the package's ``if TYPE_CHECKING:``."""
    tree = ast.parse((ROOT / Path(*package.split(".")) / "__init__.py").read_text(encoding="utf-8"))
    blocks = [n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING"]
    return {
        (node.module, alias.name)
        for block in blocks
        for node in ast.walk(block)
        if isinstance(node, ast.ImportFrom) and node.module
        for alias in node.names
    }


@pytest.mark.parametrize("package", CURATED)
def test_a_curated_package_names_its_api_once(package):
    """``__all__`` is ``_EXPORTS``'s names, the type checkers' imports name the same homes, each name is its
    home's object, and no name is that of a module of the package (importing the module would replace it)."""
    import importlib

    pkg = importlib.import_module(package)
    exports = pkg._EXPORTS
    homes = {name: f"{package}.{module}" for module, names in exports.items() for name in names}
    assert sorted(pkg.__all__) == sorted(homes) and len(homes) == sum(map(len, exports.values()))
    assert _typed_imports(package) == {(home, name) for name, home in homes.items()}
    folder = ROOT / Path(*package.split("."))
    modules = {p.stem for p in folder.glob("*.py")} | {p.parent.name for p in folder.glob("*/__init__.py")}
    assert not set(homes) & modules, "a name that is also a module of the package"
    for name, home in homes.items():
        assert getattr(pkg, name) is getattr(importlib.import_module(home), name)


def test_the_curated_packages_import_nothing_heavy():
    """Importing a package costs nothing until a name is used: no torch, no captum, no matplotlib."""
    import subprocess
    import sys

    code = f"import sys, {', '.join(CURATED)}; print(sorted({{'torch', 'captum', 'matplotlib'}} & set(sys.modules)))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert res.stdout.strip() == "[]", res.stdout


#: Imports of a curated name through a module other than its home, in files other engineers are changing
#: right now (path -> names); take an entry out once the file imports them from the package.
ROUTE_ALLOW: dict[str, set[str]] = {}


def second_routes() -> dict[str, set[str]]:
    """Per file, the curated names it imports through another module than the package or the name's home."""
    import importlib

    homes = {
        (package, name): f"{package}.{module}"
        for package in CURATED
        for module, names in importlib.import_module(package)._EXPORTS.items()
        for name in names
    }
    folders = (*PACKAGES, "tests", "tutorials", "benchmarks", "tools", "experiments")
    found: dict[str, set[str]] = {}
    for path in sorted(p for folder in folders for p in (ROOT / folder).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                package = ".".join(node.module.split(".")[:2])
                for alias in node.names:
                    if node.module != package and homes.get((package, alias.name), node.module) != node.module:
                        found.setdefault(_rel(path), set()).add(alias.name)
    return found


def test_a_curated_name_has_one_route():
    """``from xfuzzy.optim import PSOConfig`` (the package) or its home module, never another module that
    happens to import it (``xfuzzy.optim.movbpso``)."""
    new = {k: v - ROUTE_ALLOW.get(k, set()) for k, v in second_routes().items()}
    assert not {k: v for k, v in new.items() if v}, "import these names from their package"


def _make_recipe(target: str) -> str:
    """The recipe lines (tab-indented, continuations included) of a Makefile target."""
    import re

    text = (ROOT / "Makefile").read_text(encoding="utf-8")
    m = re.search(rf"^{re.escape(target)}:.*\n((?:\t.*\n)*)", text, flags=re.M)
    assert m, f"no {target} target in the Makefile"
    return m.group(1)


def test_benchmarks_are_listed_and_run_by_make_bench():
    """``benchmarks/`` holds only speed and scale benchmarks, ``bench_*.py``: each in its README's list and
    in ``make bench``; a study of a model or a run lives in ``experiments/``."""
    readme = (ROOT / "benchmarks" / "README.md").read_text(encoding="utf-8")
    recipe = _make_recipe("bench")
    scripts = sorted(p.name for p in (ROOT / "benchmarks").glob("*.py"))
    assert scripts, "no benchmark found"
    assert not [s for s in scripts if not s.startswith("bench_")], "a study goes to experiments/"
    assert not [s for s in scripts if f"`{s}`" not in readme], "list every benchmark in benchmarks/README.md"
    assert not [s for s in scripts if f"benchmarks/{s}" not in recipe], "make bench runs every benchmark"


def test_experiments_are_named_in_their_page():
    """Every script of ``experiments/`` is named, by its path, in ``docs/experiments.md``."""
    page = (ROOT / "docs" / "experiments.md").read_text(encoding="utf-8")
    scripts = sorted(p.name for p in (ROOT / "experiments").glob("*.py"))
    assert scripts, "no experiment found"
    assert not [s for s in scripts if f"experiments/{s}" not in page], "name it in docs/experiments.md"
