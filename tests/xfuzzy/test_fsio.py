"""xfuzzy.fsio: atomic files and folders, the foreign-folder guard, the camera-settings validator."""

import dataclasses

import numpy as np
import pytest

from sim2d import CameraConfig
from xfuzzy.fsio import (
    FieldError,
    ForeignFolderError,
    atomic_folder,
    camera_from_dict,
    refuse_foreign_folder,
    write_json_atomic,
    write_npz_atomic,
)


def test_atomic_folder_replaces_the_old_one_as_a_whole(tmp_path):
    out = tmp_path / "report"
    with atomic_folder(out) as tmp:
        (tmp / "a.txt").write_text("one")
    with atomic_folder(out) as tmp:
        (tmp / "b.txt").write_text("two")
    assert sorted(p.name for p in out.iterdir()) == ["b.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]  # no temporary or old sibling left


def test_atomic_folder_keeps_the_old_one_on_failure(tmp_path):
    out = tmp_path / "report"
    with atomic_folder(out) as tmp:
        (tmp / "a.txt").write_text("one")
    with pytest.raises(RuntimeError), atomic_folder(out) as tmp:
        (tmp / "half.txt").write_text("half")
        raise RuntimeError("crash while writing")
    assert (out / "a.txt").read_text() == "one" and not (out / "half.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def test_atomic_files_leave_no_temporary(tmp_path):
    write_json_atomic(tmp_path / "a.json", {"x": 1})
    write_npz_atomic(tmp_path / "sub" / "a.npz", {"x": np.arange(3)})
    with np.load(tmp_path / "sub" / "a.npz") as data:
        assert data["x"].tolist() == [0, 1, 2]
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a.json", "a.npz", "sub"]
    with pytest.raises(ValueError):
        write_json_atomic(tmp_path / "nan.json", {"x": float("nan")})
    assert not (tmp_path / "nan.json").exists()


def test_foreign_folder_guard(tmp_path):
    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs" / "thesis.tex").write_text("x")
    (tmp_path / "file").write_text("x")
    kwargs = {"ours": lambda p: (p / "model.json").exists(), "not_ours": "not ours; pass --force"}
    refuse_foreign_folder(tmp_path / "missing", force=False, **kwargs)
    refuse_foreign_folder(tmp_path / "theirs", force=True, **kwargs)
    with pytest.raises(ForeignFolderError, match="theirs: not ours; pass --force"):
        refuse_foreign_folder(tmp_path / "theirs", force=False, **kwargs)
    with pytest.raises(ForeignFolderError, match="--out X: exists and is not a folder"):
        refuse_foreign_folder(tmp_path / "file", force=True, label="--out X", **kwargs)


@pytest.mark.parametrize(
    "change, field",
    [
        ({"width": True}, "c.width"),
        ({"fov_deg": float("inf")}, "c.fov_deg"),
        ({"zoom": 2}, "c"),
        ({"width": 0}, "c.width"),
        ({"height": 5000}, "c.height"),
        ({"vertical_zoom": 0.0}, "c.vertical_zoom"),
        ({"supersample": 9}, "c.supersample"),
        ({"vertical_zoom": "2"}, "c.vertical_zoom"),
    ],
)
def test_camera_validator_names_the_field(change, field):
    values = {**dataclasses.asdict(CameraConfig()), "recorded": True, **change}
    with pytest.raises(FieldError) as err:
        camera_from_dict(values, "model.json", "c")
    assert err.value.field == field and err.value.file == "model.json"


def test_camera_validator_round_trips_and_needs_every_field():
    cam = CameraConfig(width=32, height=24, yaw_deg=30.0)
    assert camera_from_dict(dataclasses.asdict(cam), "f", "c") == cam
    values = dataclasses.asdict(cam)
    del values["ambient"]
    with pytest.raises(FieldError, match="missing \\['ambient'\\]"):
        camera_from_dict(values, "f", "c")
    zoomed = CameraConfig(vertical_zoom=2.0)
    assert camera_from_dict(dataclasses.asdict(zoomed), "f", "c") == zoomed
    older = dataclasses.asdict(CameraConfig())
    del older["vertical_zoom"]  # written before the field existed: square pixels, as then
    assert camera_from_dict(older, "f", "c") == CameraConfig()


def test_the_same_tensors_give_the_same_bytes_in_every_process(tmp_path):
    """safetensors writes its metadata in hash order; the file is made canonical, so runs with one seed
    write identical bundles."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np; from xfuzzy.fsio import save_tensors_atomic; "
        "save_tensors_atomic(sys.argv[1], {'w': np.arange(4.0)}, {'kind': 'tsk', 'schema_version': '1', 'a': 'b'})"
    )
    files = [tmp_path / f"w{i}.safetensors" for i in range(4)]
    for f in files:
        subprocess.run([sys.executable, "-c", code, str(f)], check=True)
    assert len({f.read_bytes() for f in files}) == 1
    from xfuzzy.bundle import load_tensors

    assert load_tensors(files[0])["w"].tolist() == [0.0, 1.0, 2.0, 3.0]
