"""A pickle handed to any command is refused and never unpickled (test: loading it would create a file)."""

import pickle
from pathlib import Path

import pytest

from xfuzzy.cli import main


class _Evil:
    def __init__(self, target: Path) -> None:
        self.target = target

    def __reduce__(self):
        return (Path.touch, (self.target,))


@pytest.fixture
def evil(tmp_path):
    marker = tmp_path / "pwned"
    files = {}
    for name in ["model.pt", "weights.pkl", "innocent_name", "bundle.json"]:
        p = tmp_path / name
        p.write_bytes(pickle.dumps(_Evil(marker)))
        files[name] = p
    return marker, files


@pytest.mark.parametrize("name", ["model.pt", "weights.pkl", "innocent_name", "bundle.json"])
def test_every_command_refuses_a_pickle(evil, tmp_path, capsys, name):
    marker, files = evil
    f = str(files[name])
    commands = [
        ["evaluate", f, "--out", str(tmp_path / "e")],
        ["export", f, "--out", str(tmp_path / "x")],
        ["explain", f, "--out", str(tmp_path / "r")],
        ["train-fnn", "--inputs", "cnn", "--cnn", f, "--out", str(tmp_path / "t"), "--generations", "1"],
        ["train-fnn", "--init", f, "--out", str(tmp_path / "t2"), "--generations", "1"],
        ["train-cnn", "--dataset", f, "--out", str(tmp_path / "c")],
    ]
    for argv in commands:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "pickle" in err and "\n" not in err.strip(), (argv, err)
    assert not marker.exists()
