"""Tests of model bundles: round trip, validation errors naming file and field, atomic writes."""

from __future__ import annotations

import json
import pickle
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import xfuzzy.bundle as bundle
from xfuzzy.bundle import (
    BundleError,
    BundleKind,
    load_bundle,
    load_tensors,
    read_model_json,
    save_bundle,
    save_tensors_atomic,
    write_json_atomic,
)
from xfuzzy.fuzzy.labels import LabelScale, rule_table
from xfuzzy.fuzzy.tsk import TSK


def controller(seed: int = 0, shoulders: bool = False) -> TSK:
    return TSK.uniform(np.random.default_rng(seed), shoulders=shoulders)


@pytest.fixture
def saved(tmp_path: Path) -> Path:
    return save_bundle(controller(), tmp_path / "fnn")


def edit_json(folder: Path, change: Callable[[dict[str, Any]], None]) -> None:
    path = folder / "model.json"
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))  # json.dumps writes NaN as the (non-standard) token NaN


# -- round trip -----------------------------------------------------------------------------------


@pytest.mark.parametrize("shoulders", [False, True])
def test_round_trip_gives_identical_outputs(tmp_path: Path, shoulders: bool) -> None:
    tsk = controller(1, shoulders)
    folder = save_bundle(tsk, tmp_path / "fnn", metadata={"seed": 1})
    loaded = load_bundle(folder)
    assert isinstance(loaded, TSK) and loaded == tsk
    x = np.random.default_rng(2).uniform(-1, 11, (500, 4))
    np.testing.assert_array_equal(loaded.output(x), tsk.output(x))
    assert load_bundle(folder, kind="tsk") == tsk
    assert sorted(p.name for p in folder.iterdir()) == [
        "model.json",
        "rules.fis",
        "rules.fll",
        "weights.safetensors",
    ]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left


def test_model_json_says_what_the_model_is(saved: Path) -> None:
    data = read_model_json(saved)
    assert data["schema_version"] == bundle.SCHEMA_VERSION and data["kind"] == "tsk"
    config = data["config"]
    assert config["n_rules"] == 10 and config["n_inputs"] == 4
    assert config["input_names"] == ["S1", "S2", "S3", "S4"] and config["output_name"] == "steer"
    assert config["membership"] == "gaussian" and config["shoulders"] is False
    assert config["membership_formula"] == "mu = exp(-((d - m) / s)^2)"
    assert config["label_scale"] == LabelScale().to_dict()
    assert [v["name"] for v in data["inputs"]] == ["S1", "S2", "S3", "S4"]
    assert data["output"]["unit"] == "rad/s" and "left" in data["output"]["meaning"]
    assert data["labels"] == rule_table(controller()).to_dict()
    assert data["weights"]["tensors"]["centres"] == {"dtype": "float64", "shape": [10, 4]}
    tensors = load_tensors(saved / "weights.safetensors")
    assert {k: v.dtype for k, v in tensors.items()} == dict.fromkeys(("centres", "widths", "consequents"), np.float64)


def test_rules_fll_in_the_bundle_loads_in_pyfuzzylite(saved: Path) -> None:
    fl = pytest.importorskip("fuzzylite")
    engine = fl.FllImporter().from_file(saved / "rules.fll")
    x = np.array([1.0, 2.0, 0.5, 3.0])
    for j, v in enumerate(engine.input_variables):
        v.value = x[j]
    engine.process()
    assert float(engine.output_variables[0].value[0]) == pytest.approx(float(controller().output(x)), abs=1e-12)


# -- validation: every error names the file and the field -----------------------------------------


@pytest.mark.parametrize(
    ("change", "field", "problem"),
    [
        (lambda d: d["config"].pop("shoulders"), "config.shoulders", "missing"),
        (lambda d: d.pop("labels"), "labels", "missing"),
        (lambda d: d["config"].update(shoulders="yes"), "config.shoulders", "bool"),
        (lambda d: d["config"].update(n_rules=10.0), "config.n_rules", "integer"),
        (
            lambda d: d["weights"]["tensors"]["centres"].update(shape=[10, 3]),
            "weights.tensors.centres.shape",
            "[10, 4]",
        ),
        (lambda d: d["config"].update(input_names=["S1", "S2", "S3"]), "config.input_names", "4 strings"),
        (lambda d: d["labels"]["rows"].pop(), "labels.rows", "10 rows"),
        (
            lambda d: d["config"]["label_scale"].update(high_from=float("nan")),
            "config.label_scale.high_from",
            "nan",
        ),
        (
            lambda d: d["labels"]["rows"][2].update(consequent=float("inf")),
            "labels.rows[2].consequent",
            "inf",
        ),
        (lambda d: d.update(kind="cnn2"), "kind", "unknown kind 'cnn2'"),
        (lambda d: d.update(schema_version=99), "schema_version", "unknown version 99"),
        (lambda d: d["config"].update(membership="triangle"), "config.membership", "gaussian"),
    ],
)
def test_malformed_model_json_names_file_and_field(
    saved: Path, change: Callable[[dict[str, Any]], None], field: str, problem: str
) -> None:
    edit_json(saved, change)
    with pytest.raises(BundleError) as err:
        load_bundle(saved)
    assert err.value.file == str(saved / "model.json")
    assert err.value.field == field
    assert problem in str(err.value) and str(saved / "model.json") in str(err.value)
    assert isinstance(err.value, ValueError)


def test_model_json_that_is_not_json(saved: Path) -> None:
    (saved / "model.json").write_text("{ not json")
    with pytest.raises(BundleError, match=r"model\.json: not valid JSON"):
        load_bundle(saved)
    with pytest.raises(BundleError, match="file missing"):
        load_bundle(saved.parent / "nowhere")


def _rewrite_weights(folder: Path, change: Callable[[dict[str, np.ndarray]], None]) -> None:
    tensors = load_tensors(folder / "weights.safetensors")
    change(tensors)
    save_tensors_atomic(folder / "weights.safetensors", tensors)


@pytest.mark.parametrize(
    ("change", "field", "problem"),
    [
        (lambda t: t["centres"].__setitem__((3, 1), np.nan), "centres", "NaN"),
        (lambda t: t["consequents"].__setitem__(0, np.inf), "consequents", "NaN or inf"),
        (lambda t: t.update(widths=t["widths"][:, :3].copy()), "widths", "shape [10, 4]"),
        (lambda t: t.update(widths=t["widths"].astype(np.float32)), "widths", "float64"),
        (lambda t: t["widths"].__setitem__((0, 0), -0.5), "widths", "positive"),
        (lambda t: t.update(extra=np.zeros(2)), None, "expected tensors"),
    ],
)
def test_bad_weights_name_the_weights_file_and_tensor(
    saved: Path, change: Callable[[dict[str, np.ndarray]], None], field: str | None, problem: str
) -> None:
    _rewrite_weights(saved, change)
    with pytest.raises(BundleError) as err:
        load_bundle(saved)
    assert err.value.file == str(saved / "weights.safetensors") and err.value.field == field
    assert problem in str(err.value)


def test_rules_fll_must_agree_with_the_weights(saved: Path) -> None:
    path = saved / "rules.fll"
    text, n = re.subn(r"(term: r1 Constant )\S+", r"\g<1>0.123456789", path.read_text())
    assert n == 1
    path.write_text(text)
    with pytest.raises(BundleError, match=r"rules\.fll: does not describe"):
        load_bundle(saved)
    path.unlink()
    with pytest.raises(BundleError, match=r"rules\.fll: file missing"):
        load_bundle(saved)


class _Trap:
    """Unpickling this touches a marker file: proof that a loader executed code."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (Path.touch, (self.marker,))


def test_loading_never_unpickles(saved: Path, tmp_path: Path) -> None:
    marker = tmp_path / "executed"
    (saved / "weights.safetensors").write_bytes(pickle.dumps(_Trap(marker)))
    with pytest.raises(BundleError, match="safetensors"):
        load_bundle(saved)
    assert not marker.exists()


# -- atomic writing and overwrite rules -----------------------------------------------------------


def test_overwrites_a_bundle_but_not_other_folders(tmp_path: Path) -> None:
    folder = save_bundle(controller(0), tmp_path / "fnn")
    save_bundle(controller(1), folder)  # a bundle may be replaced
    assert load_bundle(folder) == controller(1)
    other = tmp_path / "notes"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    with pytest.raises(BundleError, match="not a bundle; pass force=True"):
        save_bundle(controller(), other)
    assert (other / "keep.txt").read_text() == "mine"
    save_bundle(controller(), other, force=True)
    assert load_bundle(other) == controller() and not (other / "keep.txt").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    save_bundle(controller(), empty)
    (tmp_path / "file").write_text("x")
    with pytest.raises(BundleError, match="not a folder"):
        save_bundle(controller(), tmp_path / "file")


def test_a_failed_write_leaves_the_old_bundle_untouched(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    folder = save_bundle(controller(0), tmp_path / "fnn")
    before = {p.name: p.read_bytes() for p in folder.iterdir()}

    def broken_fis(*args: Any, **kwargs: Any) -> str:
        raise RuntimeError("disk full")

    monkeypatch.setattr(bundle, "to_fis", broken_fis)
    with pytest.raises(RuntimeError, match="disk full"):
        save_bundle(controller(1), folder)
    with pytest.raises(RuntimeError, match="disk full"):
        save_bundle(controller(1), tmp_path / "new")
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fnn"]  # no half-written bundle, no temporaries


def test_swarms_are_not_bundles(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="one controller"):
        save_bundle(TSK.uniform(np.random.default_rng(0), swarm_size=2), tmp_path / "swarm")
    assert not (tmp_path / "swarm").exists()
    with pytest.raises(TypeError, match="no bundle kind"):
        save_bundle({"not": "a model"}, tmp_path / "x")


def test_generic_helpers(tmp_path: Path) -> None:
    with pytest.raises(ValueError):
        write_json_atomic(tmp_path / "bad.json", {"x": float("nan")})
    assert list(tmp_path.iterdir()) == []
    write_json_atomic(tmp_path / "ok.json", {"x": 0.1})
    assert json.loads((tmp_path / "ok.json").read_text()) == {"x": 0.1}
    arrays = {"a": np.arange(6.0).reshape(2, 3), "b": np.array([1, 2], dtype=np.int32)}
    save_tensors_atomic(tmp_path / "t.safetensors", arrays, {"note": "x"})
    back = load_tensors(tmp_path / "t.safetensors")
    assert back.keys() == arrays.keys() and all(np.array_equal(back[k], arrays[k]) for k in arrays)
    assert back["b"].dtype == np.int32


def test_other_kinds_plug_in(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    class Toy:
        def __init__(self, value: float) -> None:
            self.value = value

    def write(model: Toy, folder: Path) -> dict[str, Any]:
        save_tensors_atomic(folder / "weights.safetensors", {"value": np.array([model.value])})
        return {"config": {}}

    def read(folder: Path, data: Any) -> Toy:
        return Toy(float(load_tensors(folder / "weights.safetensors")["value"][0]))

    monkeypatch.setitem(bundle._KINDS, "toy", BundleKind("toy", Toy, write, read))
    folder = save_bundle(Toy(2.5), tmp_path / "toy")
    assert read_model_json(folder)["kind"] == "toy"
    assert load_bundle(folder).value == 2.5
    with pytest.raises(BundleError, match="expected 'tsk', got 'toy'"):
        load_bundle(folder, kind="tsk")
