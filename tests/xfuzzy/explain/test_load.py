"""The one loader of a saved controller (xfuzzy.explain.load): what evaluate, explain and explore drive.

Tiny bundles as tests/test_cli_fresh.py makes them: a TSK from random particles, an untrained small CNN on
a 16 x 16 camera, and a hybrid of both; the hybrid's CNN records bf16 as its arithmetic, so the override
and this CPU's fallback both show.
"""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import xfuzzy.explain
from sim2d import Camera, CameraConfig, load_world
from xfuzzy.bundle import BundleError, save_bundle
from xfuzzy.control.evaluate import EvalConfig, evaluate
from xfuzzy.control.hybrid import HybridController
from xfuzzy.control.rollout import LidarInput, RolloutConfig
from xfuzzy.explain.load import LoadedController, load_controller
from xfuzzy.explain.run import load_target
from xfuzzy.explore.state import Explorer
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.inference import cpu_supports_bf16
from xfuzzy.vision.models import CNNConfig, DistanceCNN

CAMERA = CameraConfig(width=16, height=16)
TRAINED = {"trained_in_worlds": ["train", "train_cross"]}


@pytest.fixture(scope="module")
def bundles(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """tsk/ (a lidar TSK), run/bundle/ (the same in a training folder), cnn/, hybrid/ (bf16 recorded),
    hybrid32/ (the same CNN, fp32 recorded)."""
    root = tmp_path_factory.mktemp("load")
    tsk = TSK.uniform(np.random.default_rng(0))
    save_bundle(tsk, root / "tsk", metadata=TRAINED)
    save_bundle(tsk, root / "run" / "bundle")
    net = DistanceCNN(CNNConfig(image_size=16, filters=4, hidden=8), generator=torch.Generator().manual_seed(0))
    net.camera = CAMERA
    save_bundle(net, root / "cnn")
    save_bundle(HybridController(cnn=net, fnn=tsk, camera=CAMERA), root / "hybrid32", metadata=TRAINED)
    net.inference = "bf16"
    save_bundle(HybridController(cnn=net, fnn=tsk, camera=CAMERA), root / "hybrid", metadata=TRAINED)
    return root


def test_a_lidar_bundle_and_a_training_folder(bundles: Path) -> None:
    for path in (bundles / "tsk", bundles / "run"):
        loaded = load_controller(path)
        assert isinstance(loaded, LoadedController)
        assert (loaded.kind, loaded.label, loaded.camera, loaded.hybrid) == ("tsk", "lidar FNN", None, None)
        assert isinstance(loaded.source, LidarInput) and loaded.estimator is None
        assert loaded.precision is None and not loaded.precision_overridden and loaded.precision_note is None
        assert loaded.sim.camera == CameraConfig()  # drives in the default simulator
    assert load_controller(bundles / "run").folder == bundles / "run" / "bundle"
    assert load_controller(bundles / "run").trained_worlds == ("train",)  # none recorded
    assert load_controller(bundles / "tsk").trained_worlds == ("train", "train_cross")
    assert load_controller(bundles / "tsk", precision="fp32").precision is None  # no CNN to run


def test_a_hybrid_runs_in_its_bundles_arithmetic(bundles: Path) -> None:
    loaded = load_controller(bundles / "hybrid")
    assert (loaded.kind, loaded.label, loaded.camera) == ("hybrid", "hybrid FNN (cnn-multitask)", CAMERA)
    assert loaded.sim.camera == CAMERA and loaded.trained_world == "train"
    assert loaded.recorded_precision == "bf16" and not loaded.precision_overridden
    native = cpu_supports_bf16()
    assert loaded.precision == ("bf16" if native else "fp32")
    assert loaded.estimator.bf16 == native
    assert (loaded.precision_note is None) == native  # a CPU without bf16 says it runs fp32 instead
    own = load_controller(bundles / "hybrid32")
    assert (own.precision, own.recorded_precision, own.precision_note) == ("fp32", "fp32", None)


def test_precision_overrides_the_bundles_and_says_so(bundles: Path) -> None:
    loaded = load_controller(bundles / "hybrid", precision="fp32")
    assert loaded.precision == "fp32" and loaded.recorded_precision == "bf16" and loaded.precision_overridden
    assert not loaded.estimator.bf16
    assert loaded.precision_note is not None and "--precision" in loaded.precision_note
    same = load_controller(bundles / "hybrid32", precision="fp32")  # the bundle's own: nothing overridden
    assert not same.precision_overridden and same.precision_note is None
    with pytest.raises(ValueError, match="precision"):
        load_controller(bundles / "hybrid", precision="fp16")


@pytest.mark.parametrize(
    "name, said",
    [
        ("cnn", "a 'cnn' bundle is not a controller (give a tsk or hybrid bundle)"),
        ("nothing", "not a bundle (no model.json) and no bundle/ inside"),
        ("hybrid/fnn", "a TSK trained on 'cnn' inputs needs its hybrid bundle"),
        ("model.pt", "pickle files are never loaded"),
    ],
)
def test_bad_paths_get_one_line_naming_them(bundles: Path, name: str, said: str) -> None:
    (bundles / "nothing").mkdir(exist_ok=True)
    (bundles / "model.pt").write_bytes(b"\x80\x04N.")
    with pytest.raises(BundleError) as err:
        load_controller(bundles / name)
    assert said in str(err.value) and str(bundles / name) in str(err.value) and "\n" not in str(err.value)


def test_evaluate_explain_and_explore_drive_with_the_same_arithmetic(bundles: Path) -> None:
    """The same loader behind each command: the same estimator and the same inputs from the same start."""
    world = load_world("train")
    evaluated = load_controller(bundles / "hybrid")  # what xfuzzy evaluate drives
    explained = load_target(bundles / "hybrid").loaded
    explorer = Explorer(load_controller(bundles / "hybrid"), world)
    estimators = [evaluated.estimator, explained.estimator, explorer.loaded.estimator]
    assert len({(e.path, e.threads.threads, e.bf16) for e in estimators}) == 1
    assert evaluated.label == explained.label == explorer.loaded.label
    config = EvalConfig(max_steps=3, n_starts=1, rollout=RolloutConfig(sim=evaluated.sim))
    runs = [
        evaluate(evaluated.controller, world, evaluated.source, config)[1],
        evaluate(explained.controller, world, explained.source, config)[1],
        evaluate(explorer.loaded.controller, world, explorer.source(), config)[1],
    ]
    first = [r.inputs[0, 0] for r in runs if r.inputs is not None]
    assert len(first) == 3 and all(np.array_equal(first[0], f) for f in first[1:])
    start = world.start_poses[0]
    frame = Camera(world, CAMERA).render(np.array([[start.x, start.y, start.theta]]))
    np.testing.assert_array_equal(explorer.loaded.estimator(frame)[0], first[0])  # what the page shows there


def test_the_package_names_are_imported_on_first_use() -> None:
    """xfuzzy.explain re-exports its names lazily (loading a controller imports neither torch nor captum)."""
    tree = ast.parse(Path(xfuzzy.explain.__file__).read_text(encoding="utf-8"))
    typing_only = next(n for n in tree.body if isinstance(n, ast.If))  # the block under TYPE_CHECKING
    typed = {
        (node.module.rsplit(".", 1)[-1], alias.name)
        for node in ast.walk(typing_only)
        if isinstance(node, ast.ImportFrom) and node.module
        for alias in node.names
    }
    homes = xfuzzy.explain._HOMES
    assert typed == {(home, name) for name, home in homes.items()}
    assert set(xfuzzy.explain.__all__) == {*homes, "jsonable"}
    for name, home in homes.items():
        assert getattr(xfuzzy.explain, name) is getattr(importlib.import_module(f"xfuzzy.explain.{home}"), name)
    assert callable(xfuzzy.explain.jsonable)  # the function, not its module
    code = "import sys, xfuzzy.explain.load; print('torch' in sys.modules, 'captum' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert res.stdout.split() == ["False", "False"]
