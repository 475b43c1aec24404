"""Every CLI verb that reads a bundle, on every bundle kind, each in a fresh interpreter.

The tests that call ``main()`` in-process share one interpreter that has imported everything, which
hid that a hybrid bundle could not be loaded by a fresh ``xfuzzy evaluate``. Here every command is a
new ``python -m xfuzzy.cli`` process, on tiny bundles (a TSK from random particles, an untrained small
CNN, a hybrid of both) and tiny budgets. A verb that does not apply to a kind exits 2 with one line
that names the bundle and its kind, and writes nothing.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from sim2d import CameraConfig
from sim2d.world import WORLDS_DIR
from xfuzzy.bundle import load_bundle, save_bundle
from xfuzzy.cli import build_parser
from xfuzzy.control.hybrid import HybridController
from xfuzzy.fuzzy.fll_read import from_fll
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import CNNConfig, DistanceCNN

KINDS = ("tsk", "cnn", "hybrid")
EXPLAIN = ["--images", "1", "--timeline-steps", "5"]
SWEEP = ["--seeds", "0", "--particles", "2", "--generations", "1", "--steps", "5", "--eval-steps", "5"]
TRAIN = ["--particles", "2", "--generations", "1", "--steps", "5", "--verify-steps", "5", "--starts", "1"]
#: Verbs that read no bundle (they make data sets, CNN bundles or a whole run from scratch, or a world file:
#: tests/sim2d/test_generate.py runs ``xfuzzy world`` in a fresh process).
NO_BUNDLE_VERBS = {"demo", "world"}
#: Verbs that serve until stopped: tests/explore/test_cli.py runs them on every kind of bundle in a fresh process.
SERVING_VERBS = {"explore"}
#: A tiny collection (60 frames: enough episodes for the three splits).
COLLECT = ["--n", "60", "--robots", "8", "--episode-steps", "40", "--quiet"]


def _tiny_net(camera: CameraConfig) -> DistanceCNN:
    size = camera.width
    net = DistanceCNN(CNNConfig(image_size=size, filters=4, hidden=8), generator=torch.Generator().manual_seed(0))
    net.camera = camera
    return net


@pytest.fixture(scope="session")
def bundles(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """tsk/, cnn/, hybrid/ (the default 64 x 64 camera), cnn16/, hybrid16/ (a 16 x 16 camera), and short.json:
    the train world with one start pose that ends in a collision after about 15 steps (a short explain)."""
    root = tmp_path_factory.mktemp("bundles")
    world = json.loads((WORLDS_DIR / "train.json").read_text())
    world["start_poses"] = [{"x": 6.5, "y": 7.4, "heading_deg": 0.0}]
    (root / "short.json").write_text(json.dumps(world))
    tsk = TSK.uniform(np.random.default_rng(0))
    save_bundle(tsk, root / "tsk")
    slopes = np.random.default_rng(1).uniform(-0.5, 0.5, (tsk.n_rules, tsk.n_inputs))
    first = TSK(tsk.centres, tsk.widths, np.c_[tsk.consequents, slopes])  # first-order rules
    save_bundle(first, root / "tsk1")
    for suffix, camera in (("", CameraConfig()), ("16", CameraConfig(width=16, height=16))):
        net = _tiny_net(camera)
        save_bundle(net, root / f"cnn{suffix}")
        save_bundle(HybridController(cnn=net, fnn=tsk, camera=camera), root / f"hybrid{suffix}")
    save_bundle(HybridController(cnn=_tiny_net(CameraConfig()), fnn=first, camera=CameraConfig()), root / "hybrid1")
    from xfuzzy.vision import CollectSettings
    from xfuzzy.vision.dataset import collect_dataset

    collect_dataset("train", 60, root / "data", settings=CollectSettings(robots=8, episode_steps=40))
    return root


def xfuzzy(*args: str | Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    """Run ``python -m xfuzzy.cli ARGS`` in a new interpreter."""
    cmd = [sys.executable, "-m", "xfuzzy.cli", *map(str, args)]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=300, check=False)


def _fresh_python(code: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=120)


# ------------------------------------------------------------------------------------------ the matrix
@dataclass(frozen=True)
class Verb:
    """One CLI use of a bundle: the command line, the kinds it applies to, and how to check success."""

    argv: Callable[[Path, Path], list[str | Path]]
    kinds: tuple[str, ...]
    check: Callable[[str, Path, Path, str], None]


def _check_evaluate(kind: str, bundle: Path, out: Path, stdout: str) -> None:
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["starts"] == 1 and metrics["max_steps"] == 10 and metrics["world"] == "train"
    assert metrics["inputs"] == ("lidar" if kind == "tsk" else "cnn-multitask")
    assert (out / "trajectory.png").stat().st_size > 0
    assert ("lidar FNN in 'train'" if kind == "tsk" else "hybrid FNN (cnn-multitask) in 'train'") in stdout


def _check_export(kind: str, bundle: Path, out: Path, stdout: str) -> None:
    fnn = bundle if kind == "tsk" else bundle / "fnn"
    assert from_fll((out / "rules.fll").read_text()) == load_bundle(fnn, kind="tsk")
    assert (out / "rules.fis").read_text().startswith("[System]")
    assert (out / "rules.md").read_text().count("\n") >= 12  # header, rule, and one line per rule
    said = f"exporting the FNN part of the hybrid bundle {bundle} (fnn/)"
    assert (said in stdout) == (kind == "hybrid")


def _check_explain(kind: str, bundle: Path, out: Path, stdout: str) -> None:
    html = (out / "index.html").read_text()
    assert ("lidar FNN" if kind == "tsk" else "hybrid FNN (cnn-multitask)") in html
    assert f"wrote {out / 'index.html'}" in stdout


def _check_training(kind: str, bundle: Path, out: Path, stdout: str) -> None:
    trained = load_bundle(out / "bundle")
    assert isinstance(trained, TSK if kind != "cnn" else HybridController)
    assert json.loads((out / "training.json").read_text())
    assert f"wrote {out / 'bundle'}" in stdout
    assert (out / "bundle" / "README.md").is_file()  # its model card


def _check_collect(kind: str, bundle: Path, out: Path, stdout: str) -> None:
    manifest = json.loads((out / "manifest.json").read_text())
    assert [d["name"].split(" (")[0] for d in manifest["drivers"]] == ["lidar FNN" if kind == "tsk" else "hybrid FNN"]
    assert manifest["counts"]["by_mode"]["controller"] > 0


def _check_cnn(kind: str, bundle: Path, out: Path, stdout: str) -> None:
    assert isinstance(load_bundle(out), DistanceCNN)
    assert json.loads((out / "metrics.json").read_text())["settings"]["initialised_from"]
    assert (out / "README.md").is_file()  # its model card


def _check_sweep(kind: str, bundle: Path, out: Path, stdout: str) -> None:
    rows = json.loads((out / "sweep.json").read_text())["rows"]
    assert [(r["seed"], r["world"], r["inputs"]) for r in rows] == [(0, "train", "cnn")]
    assert "| cnn |" in stdout


def _check_simplify(kind: str, bundle: Path, out: Path, stdout: str) -> None:
    simplified, original = load_bundle(out), load_bundle(bundle)
    assert type(simplified) is type(original)
    fnn = simplified if kind == "tsk" else simplified.fnn
    model = json.loads((out / ("model.json" if kind == "tsk" else "fnn/model.json")).read_text())
    record = model["metadata"]["simplification"]
    assert fnn.n_rules == record["rules_after"] == len(record["kept_rules"]) <= 10
    assert record["closed_loop"]["train"]["before"]["starts"] >= 1
    assert model["metadata"]["simplified_from"] == str(bundle)
    assert "Simplified" in (out / "README.md").read_text()
    assert "rules kept" in stdout and "train: survived" in stdout


def _check_surface(kind: str, bundle: Path, out: Path, stdout: str) -> None:
    data = json.loads((out / "surface.json").read_text())
    tsk = load_bundle(bundle if kind == "tsk" else bundle / "fnn", kind="tsk")
    x, y = np.array(data["x"]), np.array(data["y"])
    assert (data["x_name"], data["y_name"], len(x), len(y)) == ("S1", "S3", 5, 5)
    s2, s4 = data["fixed"]["S2"], data["fixed"]["S4"]
    grid = np.array([[[a, s2, b, s4] for b in y] for a in x])
    np.testing.assert_allclose(np.array(data["steer"]), tsk.output(grid), rtol=0, atol=1e-12)
    starts = len(json.loads((WORLDS_DIR / "train.json").read_text())["start_poses"])
    assert 0 < len(data["visited"]) <= 10 * starts  # 10 steps from each of train's start poses
    assert (out / "surface.png").read_bytes().startswith(b"\x89PNG")
    assert f"wrote {out / 'surface.json'}" in stdout


def _check_why(kind: str, bundle: Path, out: Path, stdout: str) -> None:
    from xfuzzy.explain.why import parse_sentence

    data = json.loads((out / "why.json").read_text())
    d = data["decision"]
    assert (data["step"], data["start"]) == (3, 0)
    assert abs(sum(r["contribution"] for r in d["rules"]) - data["recorded_command"]) <= 1e-9
    assert parse_sentence(d["sentence"]) == {int(k): v for k, v in d["named"].items()}
    assert d["sentence"] in stdout
    assert (out / "frame.png").exists() == (kind == "hybrid")
    assert (out / "counterfactual.png").read_bytes().startswith(b"\x89PNG")
    assert set(data["counterfactuals"]) == {"pose", "wall"}
    assert stdout.count("flips the turn") == 2 and stdout.count("changes the deciding rule") == 2


VERBS: dict[str, Verb] = {
    "evaluate": Verb(
        lambda b, o: ["evaluate", b, "--steps", "10", "--starts", "1", "--out", o], ("tsk", "hybrid"), _check_evaluate
    ),
    "export": Verb(lambda b, o: ["export", b, "--out", o], ("tsk", "hybrid"), _check_export),
    "simplify": Verb(
        lambda b, o: ["simplify", b, "--world", "train", "--steps", "20", "--held-out", "0", "--out", o],
        ("tsk", "hybrid"),
        _check_simplify,
    ),
    "explain": Verb(
        lambda b, o: ["explain", b, "--world", b.parent / "short.json", *EXPLAIN, "--out", o],
        ("tsk", "hybrid"),
        _check_explain,
    ),
    "train-fnn --init": Verb(
        lambda b, o: ["train-fnn", "--init", b, *TRAIN, "--out", o], ("tsk", "hybrid"), _check_training
    ),
    "train-fnn --cnn": Verb(
        lambda b, o: ["train-fnn", "--inputs", "cnn", "--cnn", b, *TRAIN, "--out", o], ("cnn",), _check_training
    ),
    "collect --controller": Verb(
        lambda b, o: ["collect", "--controller", b, *COLLECT, "--out", o], ("tsk", "hybrid"), _check_collect
    ),
    "train-cnn --init": Verb(
        lambda b, o: ["train-cnn", "--init", b, "--dataset", b.parent / "data", "--epochs", "1", "--quiet", "--out", o],
        ("cnn",),
        _check_cnn,
    ),
    "surface": Verb(
        lambda b, o: ["surface", b, "--x", "S1", "--y", "S3", "--steps", "10", "--grid", "5", "--out", o],
        ("tsk", "hybrid"),
        _check_surface,
    ),
    "why": Verb(
        lambda b, o: ["why", b, "--world", b.parent / "short.json", "--step", "3", "--out", o],
        ("tsk", "hybrid"),
        _check_why,
    ),
    "sweep --cnn": Verb(
        lambda b, o: ["sweep", "--inputs", "cnn", "--cnn", b, *SWEEP, "--out", o],
        ("cnn",),
        _check_sweep,
    ),
}


def test_every_verb_that_reads_a_bundle_is_in_the_matrix() -> None:
    """A new verb (or a new bundle option) must join VERBS or NO_BUNDLE_VERBS."""
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    verbs = set(sub.choices)  # type: ignore[arg-type]
    covered = {name.split()[0] for name in VERBS}
    assert verbs == covered | NO_BUNDLE_VERBS | SERVING_VERBS
    for verb, p in sub.choices.items():  # type: ignore[union-attr]
        options = {o for a in p._actions for o in a.option_strings}
        for option in ("--init", "--cnn", "--controller"):
            if option in options:
                assert any(name.startswith(verb) and option in name for name in VERBS), (verb, option)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("verb", VERBS)
def test_verb_on_kind_in_a_fresh_process(bundles: Path, tmp_path: Path, verb: str, kind: str) -> None:
    spec = VERBS[verb]
    bundle, out = bundles / kind, tmp_path / "out"
    res = xfuzzy(*spec.argv(bundle, out), cwd=tmp_path)
    if kind in spec.kinds:
        assert res.returncode == 0, res.stderr
        assert "Traceback" not in res.stderr
        spec.check(kind, bundle, out, res.stdout)
    else:
        command = verb.split()[0]
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2, res.stderr
        assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
        assert lines[0].startswith(f"xfuzzy {command}: error: ") and str(bundle) in lines[0], lines[0]
        assert f"a '{kind}' bundle" in lines[0], lines[0]
        assert not out.exists()  # refused before writing anything


#: First-order rule bases, in a bundle of their own (every verb that takes a tsk bundle) and in a hybrid
#: (the verbs that read its rules apart from its CNN: the others share the tsk's path and cost a CNN each).
FIRST_ORDER = {"tsk1": "tsk", "hybrid1": "hybrid"}
HYBRID_RULE_VERBS = ("evaluate", "explain", "why")


@pytest.mark.parametrize(
    ("verb", "variant"),
    [
        (v, k)
        for v in VERBS
        for k, kind in FIRST_ORDER.items()
        if kind in VERBS[v].kinds and (k == "tsk1" or v in HYBRID_RULE_VERBS)
    ],
)
def test_verb_on_a_first_order_bundle_in_a_fresh_process(
    bundles: Path, tmp_path: Path, verb: str, variant: str
) -> None:
    spec, bundle, out = VERBS[verb], bundles / variant, tmp_path / "out"
    res = xfuzzy(*spec.argv(bundle, out), cwd=tmp_path)
    if "--init" in verb:  # the swarm searches constant consequents: refused in one line, nothing written
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and len(lines) == 1 and "first order" in lines[0], res.stderr
        assert not out.exists()
        return
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr
    spec.check(FIRST_ORDER[variant], bundle, out, res.stdout)


@pytest.mark.parametrize("kind", KINDS)
def test_load_bundle_in_a_fresh_interpreter(bundles: Path, tmp_path: Path, kind: str) -> None:
    code = (
        "import sys; from xfuzzy.bundle import load_bundle, bundle_kinds; "
        f"m = load_bundle({str(bundles / kind)!r}); "
        "print(type(m).__name__, 'torch' in sys.modules, ','.join(bundle_kinds()))"
    )
    res = _fresh_python(code, tmp_path)
    assert res.returncode == 0, res.stderr
    name, torch_loaded, kinds = res.stdout.split()
    assert name == {"tsk": "TSK", "cnn": "DistanceCNN", "hybrid": "HybridController"}[kind]
    assert torch_loaded == str(kind != "tsk")  # a tsk bundle never imports torch
    assert kinds == "cnn,hybrid,tsk"


def test_save_bundle_in_a_fresh_interpreter_knows_every_kind(tmp_path: Path) -> None:
    """save_bundle finds a built-in kind from the model's class alone; saving a TSK imports no torch."""
    code = (
        "import sys, numpy as np; from xfuzzy.bundle import save_bundle, read_model_json; "
        "from xfuzzy.fuzzy.tsk import TSK; "
        "f = save_bundle(TSK.uniform(np.random.default_rng(1)), 'tsk'); "
        "print(read_model_json(f)['kind'], 'torch' in sys.modules); "
        "from xfuzzy.vision.models import CNNConfig, DistanceCNN; "
        "print(read_model_json(save_bundle(DistanceCNN(CNNConfig(image_size=16, filters=2, hidden=4)), 'cnn'))['kind'])"
    )
    res = _fresh_python(code, tmp_path)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["tsk", "False", "cnn"]


def test_a_hybrid_drives_from_its_own_camera(bundles: Path, tmp_path: Path) -> None:
    """evaluate, train-fnn --inputs cnn, explain and sweep render the images of the bundle's camera (16 x 16
    here), not the default 64 x 64 one (a 64-pixel frame given to a 16-pixel CNN is an error)."""
    res = xfuzzy("evaluate", bundles / "hybrid16", "--steps", "5", "--out", tmp_path / "e", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert json.loads((tmp_path / "e" / "metrics.json").read_text())["inputs"] == "cnn-multitask"
    res = xfuzzy(
        "train-fnn", "--inputs", "cnn", "--cnn", bundles / "cnn16", *TRAIN, "--out", tmp_path / "t", cwd=tmp_path
    )
    assert res.returncode == 0, res.stderr
    assert load_bundle(tmp_path / "t" / "bundle", kind="hybrid").camera == CameraConfig(width=16, height=16)
    # explain (its evaluation run and the report's frames) and sweep (training and evaluation) too
    res = xfuzzy(
        "explain", bundles / "hybrid16", "--world", bundles / "short.json", *EXPLAIN, "--truth-frames", "0",
        "--out", tmp_path / "x", cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "x" / "index.html").is_file()
    res = xfuzzy("sweep", "--inputs", "cnn", "--cnn", bundles / "cnn16", *SWEEP, "--out", tmp_path / "s", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert json.loads((tmp_path / "s" / "sweep.json").read_text())["rows"]


NASTY_NAMES = [
    "$x^2$",
    r"a $\undefinedcommand{$ b",
    r"50% & #1 ~ \textbf{x} _{y}^z $\frac12$ $",
    "_starts with an underscore",
]


@pytest.mark.parametrize("name", NASTY_NAMES)
def test_world_names_reach_the_figure_as_plain_text(bundles: Path, tmp_path: Path, name: str) -> None:
    """A world named with mathtext or TeX specials evaluates, and its PNG is written (no mathtext error)."""
    world = json.loads((WORLDS_DIR / "train.json").read_text())
    world["name"] = name
    path = tmp_path / "world.json"
    path.write_text(json.dumps(world))
    out = tmp_path / "out"
    res = xfuzzy("evaluate", bundles / "tsk", "--world", path, "--steps", "5", "--out", out, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    assert json.loads((out / "metrics.json").read_text())["world"] == name
    assert (out / "trajectory.png").read_bytes().startswith(b"\x89PNG")
    assert f"in '{name}'" in res.stdout


def test_explain_methods_pick_the_reports_saliency_sections(bundles: Path, tmp_path: Path) -> None:
    """``explain --methods`` on a cnn-bearing (hybrid) bundle: a section per chosen method and none for the
    others, and the ground-truth table of those methods beside the random and uniform maps."""
    out = tmp_path / "out"
    world = bundles / "short.json"
    res = xfuzzy(
        "explain", bundles / "hybrid", "--world", world, *EXPLAIN, "--methods", "ig, gradcam,occlusion",
        "--truth-frames", "3", "--out", out, cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    html = (out / "index.html").read_text()
    for method in ("ig", "gradcam", "occlusion"):
        assert f'id="saliency-{method}"' in html
        assert f'<li data-method="{method}">' in html  # its sentence on trusting it here
    assert 'id="saliency-smoothgrad"' not in html and 'data-method="smoothgrad"' not in html
    table = html[html.index('id="truth-table"') : html.index("</table>", html.index('id="truth-table"'))]
    assert table.count("<tr>") == 1 + 3 * 2 + 2  # header, 3 methods x 2 heads, random and uniform maps
    assert "random map" in table and "uniform map" in table
    assert (out / "assets" / "randomisation.png").stat().st_size > 0
    assert (out / "assets" / "truth_multitask.png").stat().st_size > 0


def test_explain_refuses_an_unknown_method_in_one_line(bundles: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = xfuzzy("explain", bundles / "hybrid", "--methods", "ig,lime", "--out", out, cwd=tmp_path)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert lines[0].startswith("xfuzzy explain: error: --methods: unknown method 'lime'"), lines[0]
    for name in ("occlusion", "smoothgrad", "saliency", "ig", "gradientshap", "gradcam"):
        assert name in lines[0]
    assert not out.exists()


def test_explain_default_methods_are_the_papers_two(bundles: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = xfuzzy(
        "explain", bundles / "hybrid", "--world", bundles / "short.json", *EXPLAIN, "--truth-frames", "0",
        "--out", out, cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    html = (out / "index.html").read_text()
    ids = [
        m
        for m in ("occlusion", "smoothgrad", "saliency", "ig", "gradientshap", "gradcam")
        if f'id="saliency-{m}"' in html
    ]
    assert ids == ["occlusion", "smoothgrad"]
    assert 'id="groundtruth"' not in html  # --truth-frames 0 leaves the check out


def test_collect_and_train_cnn_at_another_camera_size(tmp_path: Path) -> None:
    """collect --camera-size 32 --camera-supersample 2 --camera-vertical-zoom 2 --camera-fov 100 --camera-yaw 44
    records 32 x 32 anti-aliased frames with that camera, and train-cnn builds a 32-pixel CNN that keeps it; a
    size the CNN cannot take, a supersample over 4, a zoom below 1, a field of view over 150 degrees or an
    unknown training precision is refused in one line before anything is written; the CNN's model card names
    its training arithmetic."""
    data = tmp_path / "data"
    camera_flags = ["--camera-size", "32", "--camera-supersample", "2", "--camera-vertical-zoom", "2"]
    camera_flags += ["--camera-fov", "100", "--camera-yaw", "44"]
    res = xfuzzy("collect", *COLLECT, *camera_flags, "--out", data, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    camera = json.loads((data / "manifest.json").read_text())["camera"]
    assert camera["width"] == 32 and camera["supersample"] == 2 and camera["vertical_zoom"] == 2.0
    assert (camera["fov_deg"], camera["yaw_deg"]) == (100.0, 44.0)
    res = xfuzzy(
        "train-cnn", "--dataset", data, "--epochs", "1", "--precision", "fp32", "--quiet", "--out", tmp_path / "cnn",
        cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert json.loads((tmp_path / "cnn" / "metrics.json").read_text())["settings"]["precision"] == "fp32"
    assert "fp32 arithmetic" in (tmp_path / "cnn" / "README.md").read_text()  # the model card says it
    net = load_bundle(tmp_path / "cnn", kind="cnn")
    assert net.cfg.image_size == 32
    wide = CameraConfig(width=32, height=32, supersample=2, vertical_zoom=2.0, fov_deg=100.0, yaw_deg=44.0)
    assert net.camera == wide
    for flag, value, said in [
        ("--camera-size", "50", "--camera-size: expected a multiple of 16"),
        ("--camera-supersample", "5", "--camera-supersample: expected an integer from 1 to 4, got 5"),
        ("--camera-vertical-zoom", "0.5", "--camera-vertical-zoom: expected a number from 1 to 4"),
        ("--camera-vertical-zoom", "tall", "--camera-vertical-zoom: expected a number, got 'tall'"),
        ("--camera-fov", "160", "--camera-fov: expected above 0 and at most 150 degrees, got 160.0"),
        ("--camera-yaw", "left", "--camera-yaw: expected a number, got 'left'"),
    ]:
        res = xfuzzy("collect", *COLLECT, flag, value, "--out", tmp_path / "bad", cwd=tmp_path)
        assert res.returncode == 2 and said in res.stderr.strip().splitlines()[-1]
        assert not (tmp_path / "bad").exists()
    res = xfuzzy("train-cnn", "--dataset", data, "--precision", "fp16", "--out", tmp_path / "bad", cwd=tmp_path)
    assert res.returncode == 2 and "--precision: invalid choice: 'fp16'" in res.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "bad").exists()
