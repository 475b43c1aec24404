"""``xfuzzy explore`` in a fresh interpreter: it prints its URL, answers there, and stops cleanly on
SIGTERM; bad input exits 2 with one line that names what was wrong."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import urllib.request
from pathlib import Path

import pytest


def explore(*args: str | Path) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "xfuzzy.cli", "explore", *map(str, args)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run(*args: str | Path) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "xfuzzy.cli", "explore", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)


@pytest.mark.parametrize("kind", ["tsk", "hybrid"])
def test_explore_prints_its_url_serves_and_stops_on_sigterm(bundles, kind):
    proc = explore(bundles / kind, "--port", "0", "--world", "train")
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()  # printed once the server listens
        assert line.startswith("xfuzzy explore: ") and "in 'train' at http://127.0.0.1:" in line, line
        url = line.split(" at ")[1].split()[0]
        with urllib.request.urlopen(url + "api/info", timeout=60) as res:
            info = json.load(res)
        assert info["kind"] == kind and info["world"]["name"] == "train"
        with urllib.request.urlopen(url, timeout=60) as res:
            assert b"xfuzzy explore" in res.read()
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and "stopped" in err and "Traceback" not in err


def test_explore_precision_runs_a_hybrids_cnn_in_another_arithmetic_and_says_so(bundles):
    """``--precision bf16`` on an fp32 hybrid: the line after the URL is the note ``xfuzzy evaluate`` prints."""
    proc = explore(bundles / "hybrid", "--port", "0", "--world", "train", "--precision", "bf16")
    try:
        assert proc.stdout is not None
        url, note = proc.stdout.readline(), proc.stdout.readline()
        assert url.startswith("xfuzzy explore: ") and note.startswith("note: ") and "bf16" in note, (url, note)
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and "Traceback" not in err


def _one_line_error(res: subprocess.CompletedProcess[str], *said: str, usage: bool = False) -> None:
    """Exit 2 and one error line (after argparse's usage, wrapped over lines, for a bad argument) that says
    ``said``."""
    lines = res.stderr.strip().splitlines()
    usage_lines = lines[:-1]
    assert res.returncode == 2 and bool(usage_lines) == usage, res.stderr
    assert not usage_lines or (lines[0].startswith("usage: ") and all(line[:1] == " " for line in lines[1:-1]))
    assert "Traceback" not in res.stderr and all(s in lines[-1] for s in said), lines[-1]


def test_bad_input_exits_2_with_one_line(bundles, tmp_path):
    _one_line_error(run(tmp_path / "nothing", "--port", "0"), "nothing", "not a bundle")
    _one_line_error(run(bundles / "cnn", "--port", "0"), "'cnn' bundle is not a controller")
    _one_line_error(run(bundles / "tsk", "--port", "70000"), "--port", "0..65535", "70000", usage=True)
    _one_line_error(run(bundles / "tsk", "--port", "http"), "--port", "'http'", usage=True)
    _one_line_error(run(bundles / "tsk", "--port", "0", "--world", "atlantis"), "atlantis")


def test_a_taken_port_exits_2_with_one_line(bundles):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        _one_line_error(run(bundles / "tsk", "--port", str(port)), f"--port {port}", "cannot listen")
