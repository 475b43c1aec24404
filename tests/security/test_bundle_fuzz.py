"""Property-based: a mutated model.json or data set manifest either loads to a valid object that round-trips
(save again, load again, equal) or is refused with the project's error, one line naming the file and the field."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim2d import CameraConfig
from xfuzzy.bundle import BundleError, load_bundle, save_bundle
from xfuzzy.control.hybrid import HybridController
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision import CollectSettings
from xfuzzy.vision.dataset import DatasetError, collect_dataset, load_dataset
from xfuzzy.vision.models import CNNConfig, DistanceCNN

junk = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**18), 10**18),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.lists(st.integers(-3, 10**9), max_size=4),
    st.dictionaries(st.text(max_size=4), st.none(), max_size=3),
)


def _paths(obj, prefix=()):
    """Every key path of a JSON document."""
    out = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.append((*prefix, k))
            out += _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj[:3]):
            out.append((*prefix, i))
            out += _paths(v, (*prefix, i))
    return out


def _set(doc, path, value):
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value


_DELETE = object()


@pytest.fixture(scope="module")
def bundles(tmp_path_factory):
    root = tmp_path_factory.mktemp("bundles")
    tsk = TSK.uniform(np.random.default_rng(0))
    net = DistanceCNN(CNNConfig(), generator=torch.Generator().manual_seed(0))
    net.camera = CameraConfig()
    save_bundle(tsk, root / "tsk")
    save_bundle(net, root / "cnn")
    save_bundle(HybridController(cnn=net, fnn=tsk, camera=CameraConfig()), root / "hybrid")
    return root


def _same(a, b) -> bool:
    """Whether two loaded models are the same model (TSK has ==; networks compare config, camera, weights)."""
    if isinstance(a, TSK) or isinstance(b, TSK):
        return a == b
    if isinstance(a, DistanceCNN) and isinstance(b, DistanceCNN):
        sa, sb = a.state_dict(), b.state_dict()
        return (
            a.cfg == b.cfg
            and a.camera == b.camera
            and sa.keys() == sb.keys()
            and all(torch.equal(sa[k], sb[k]) for k in sa)
        )
    assert isinstance(a, HybridController) and isinstance(b, HybridController)
    return _same(a.cnn, b.cnn) and a.fnn == b.fnn and a.camera == b.camera and a.selection == b.selection


def _round_trips(model, kind, folder):
    """Save a loaded model again, load it again: the same kind and the same model."""
    again = load_bundle(save_bundle(model, folder), kind=kind)
    assert _same(model, again)


def _names_file_and_field(e: BundleError, work, mutated_path):
    """The refusal is one line that starts with a file of the bundle and names a field."""
    msg = str(e)
    assert "\n" not in msg and msg.startswith(e.file), msg
    assert Path(e.file).is_relative_to(work) and Path(e.file).name in ("model.json", "weights.safetensors", "rules.fll")
    field = e.field or ""
    assert f"field '{field}'" in msg or not field, msg
    # a broken model.json names the field it found broken (the mutated one, or one it contradicts); a file
    # that then disagrees with model.json (weights.safetensors, rules.fll) is named with what it lacks
    assert field or Path(e.file).name != "model.json", msg
    if Path(e.file) == work / "model.json" and field:
        top = str(mutated_path[0])
        assert field.split(".")[0].split("[")[0] in _RELATED.get(top, {top}), (msg, mutated_path)


#: Fields whose value other fields are checked against (a mutated n_rules is found in labels.rows, ...).
_RELATED = {
    "config": {"config", "labels", "weights", "fnn"},
    "weights": {"weights", "config"},
    "labels": {"labels", "config"},
    "input": {"input"},
}


@pytest.mark.parametrize("kind", ["tsk", "cnn", "hybrid"])
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_model_json_round_trips_or_names_the_field(bundles, tmp_path_factory, kind, data):
    src = bundles / kind
    doc = json.loads((src / "model.json").read_text())
    path = data.draw(st.sampled_from(_paths(doc)))
    value = data.draw(st.one_of(junk, st.just(_DELETE)))
    root = tmp_path_factory.mktemp("m")
    work = root / kind
    shutil.copytree(src, work)
    mutated = json.loads(json.dumps(doc))
    _set(mutated, path, value)
    (work / "model.json").write_text(json.dumps(mutated))
    try:
        model = load_bundle(work)
    except BundleError as e:
        _names_file_and_field(e, work, path)
        return
    # accepted (the mutation touched free text, metadata, or a value that is still valid): a usable model
    if _camera_gap(model):
        return  # a known gap, pinned by test_a_hybrid_whose_camera_is_not_its_cnn_s_is_refused below
    _round_trips(model, kind, root / "again")


def _camera_gap(model) -> bool:
    """A hybrid whose camera is not the one its CNN was trained on (loads today, cannot be saved)."""
    return isinstance(model, HybridController) and model.cnn.camera not in (None, model.camera)


def test_a_hybrid_whose_camera_is_not_its_cnn_s_is_refused(bundles, tmp_path):
    work = tmp_path / "hybrid"
    shutil.copytree(bundles / "hybrid", work)
    doc = json.loads((work / "model.json").read_text())
    doc["config"]["camera"]["width"] = 32
    (work / "model.json").write_text(json.dumps(doc))
    with pytest.raises(BundleError, match=r"field 'config\.camera"):
        load_bundle(work)  # save_bundle refuses this model ("the CNN was trained on images of another camera")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds") / "data"
    collect_dataset("train", 60, root, seed=0, settings=CollectSettings(robots=4, episode_steps=40))
    return root


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_manifest_is_refused_cleanly(dataset, tmp_path_factory, data):
    doc = json.loads((dataset / "manifest.json").read_text())
    path = data.draw(st.sampled_from(_paths(doc)))
    value = data.draw(st.one_of(junk, st.just(_DELETE)))
    work = tmp_path_factory.mktemp("d") / "data"
    shutil.copytree(dataset, work)
    mutated = json.loads(json.dumps(doc))
    _set(mutated, path, value)
    (work / "manifest.json").write_text(json.dumps(mutated))
    try:
        ds = load_dataset(work)
    except DatasetError as e:
        msg = str(e)
        assert "\n" not in msg and msg.startswith((str(work / "manifest.json"), str(work / "data.safetensors"))), msg
        assert "field '" in msg or "array '" in msg, msg
        return
    # accepted: the arrays agree with each other and with the manifest's frame count
    assert len(ds) == ds.manifest["counts"]["frames"] == len(ds.distances) == len(ds.in_range) == len(ds.split)


def test_nan_and_huge_weights_are_refused(bundles, tmp_path):
    from safetensors.numpy import load_file, save_file

    work = tmp_path / "tsk"
    shutil.copytree(bundles / "tsk", work)
    w = load_file(str(work / "weights.safetensors"))
    w["centres"][0, 0] = np.nan
    save_file(w, str(work / "weights.safetensors"))
    with pytest.raises(BundleError, match=r"weights\.safetensors"):
        load_bundle(work)
    doc = json.loads((bundles / "cnn" / "model.json").read_text())
    doc["config"]["image_size"] = 10**9
    (tmp_path / "cnn").mkdir()
    shutil.copytree(bundles / "cnn", tmp_path / "cnn", dirs_exist_ok=True)
    (tmp_path / "cnn" / "model.json").write_text(json.dumps(doc))
    with pytest.raises(BundleError):
        load_bundle(tmp_path / "cnn")
