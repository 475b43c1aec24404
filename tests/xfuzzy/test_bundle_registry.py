"""The bundle registry names every built-in kind; nothing registers itself as an import side effect."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from xfuzzy import bundle
from xfuzzy.bundle import BundleError, BundleKind, bundle_kinds, read_model_json


def test_every_built_in_kind_is_known_by_name() -> None:
    assert bundle_kinds() == ("cnn", "hybrid", "tsk")
    for name in bundle_kinds():
        kind = bundle._kind(name)
        assert isinstance(kind, BundleKind) and kind.name == name
        module, _, cls = bundle._BUILTIN_KINDS[name][0].partition(":")
        assert f"{kind.model_type.__module__}:{kind.model_type.__qualname__}" == f"{module}:{cls}"


def test_a_built_in_name_cannot_be_registered_again() -> None:
    with pytest.raises(ValueError, match="'cnn' is built in"):
        bundle.register_kind(BundleKind("cnn", object, lambda m, f: {}, lambda f, d: None))


def test_an_unknown_kind_lists_the_known_ones(tmp_path: Path) -> None:
    (tmp_path / "model.json").write_text(json.dumps({"schema_version": 1, "kind": "toaster"}))
    with pytest.raises(
        BundleError, match=r"field 'kind': unknown kind 'toaster'; known kinds: \['cnn', 'hybrid', 'tsk'\]"
    ):
        read_model_json(tmp_path)


def test_no_import_side_effects_and_no_cycle() -> None:
    """In a fresh interpreter: the models import no io, the bundle module imports no torch, none registers."""
    code = (
        "import sys, xfuzzy.bundle as b; print('torch' in sys.modules); "
        "import xfuzzy.vision.models, xfuzzy.control.hybrid; "
        "print('xfuzzy.vision.io' in sys.modules, sorted(b._KINDS))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split("\n")[:2] == ["False", "False []"]
