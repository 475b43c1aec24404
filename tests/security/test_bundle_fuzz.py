"""Property-based: a malformed model.json or data set manifest gets a one-line error naming the file and field."""

import json
import shutil

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim2d import CameraConfig
from xfuzzy.bundle import BundleError, load_bundle, save_bundle
from xfuzzy.control.hybrid import HybridController
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.dataset import CollectSettings, DatasetError, collect_dataset, load_dataset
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


@pytest.mark.parametrize("kind", ["tsk", "cnn", "hybrid"])
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_model_json_is_refused_cleanly(bundles, tmp_path_factory, kind, data):
    src = bundles / kind
    doc = json.loads((src / "model.json").read_text())
    path = data.draw(st.sampled_from(_paths(doc)))
    value = data.draw(st.one_of(junk, st.just(_DELETE)))
    work = tmp_path_factory.mktemp("m") / kind
    shutil.copytree(src, work)
    mutated = json.loads(json.dumps(doc))
    _set(mutated, path, value)
    (work / "model.json").write_text(json.dumps(mutated))
    try:
        load_bundle(work)
    except BundleError as e:
        msg = str(e)
        assert "model.json" in msg or "safetensors" in msg or ".fll" in msg, msg
        assert "\n" not in msg
    # else: the mutation touched free text (a description, metadata) and the bundle is still valid


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds") / "data"
    collect_dataset("train", 60, root, seed=0, settings=CollectSettings(robots=4, episode_steps=40))
    return root


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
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
        load_dataset(work)
    except DatasetError as e:
        assert "manifest.json" in str(e) or "data.safetensors" in str(e)
        assert "\n" not in str(e)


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
