"""Kill a long command with SIGKILL part-way, resume it, and get what an uninterrupted run gives."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from xfuzzy.bundle import load_tensors

XFUZZY = [sys.executable, "-m", "xfuzzy.cli"]
FNN = ["--particles", "8", "--generations", "12", "--steps", "250", "--verify-steps", "100", "--quiet", "--seed", "4"]


def _run(args, **kw):
    return subprocess.run(XFUZZY + args, capture_output=True, text=True, timeout=600, **kw)


def _kill_when(args, ready, rng, env=None) -> None:
    proc = subprocess.Popen(XFUZZY + args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    deadline = time.time() + 300
    while not ready() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(rng.uniform(0.0, 1.0))  # a random point after the first checkpoint
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()


def test_train_fnn_killed_and_resumed_equals_uninterrupted(tmp_path):
    rng = np.random.default_rng()
    ref = _run(["train-fnn", "--out", str(tmp_path / "a"), *FNN])
    assert ref.returncode == 0, ref.stderr
    b = tmp_path / "b"
    _kill_when(["train-fnn", "--out", str(b), *FNN], lambda: (b / "checkpoint.npz").exists(), rng)
    resumed = _run(["train-fnn", "--out", str(b), "--resume", *FNN])
    assert resumed.returncode == 0, resumed.stderr
    wa = load_tensors(tmp_path / "a" / "bundle" / "weights.safetensors")
    wb = load_tensors(b / "bundle" / "weights.safetensors")
    assert all(np.array_equal(wa[k], wb[k]) for k in wa)
    assert (tmp_path / "a" / "history.json").read_text() == (b / "history.json").read_text()


def test_collect_killed_and_resumed_equals_uninterrupted(tmp_path):
    rng = np.random.default_rng()
    args = ["collect", "--n", "1200", "--quiet", "--seed", "2"]
    ref = _run([*args, "--out", str(tmp_path / "a")])
    assert ref.returncode == 0, ref.stderr
    b = tmp_path / "b"
    _kill_when(
        [*args, "--out", str(b)], lambda: any(Path(b / "parts").glob("*")) if (b / "parts").exists() else False, rng
    )
    resumed = _run([*args, "--out", str(b), "--resume"])
    assert resumed.returncode == 0, resumed.stderr
    da = load_tensors(tmp_path / "a" / "data.safetensors")
    db = load_tensors(b / "data.safetensors")
    assert all(np.array_equal(da[k], db[k]) for k in da)


def test_train_cnn_killed_and_resumed_equals_uninterrupted(tmp_path):
    rng = np.random.default_rng()
    data = tmp_path / "data"
    assert _run(["collect", "--n", "600", "--quiet", "--out", str(data)]).returncode == 0
    args = ["train-cnn", "--dataset", str(data), "--epochs", "4", "--quiet", "--seed", "1"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    ref = _run([*args, "--out", str(tmp_path / "a")], env=env)
    assert ref.returncode == 0, ref.stderr
    b = tmp_path / "b"
    _kill_when([*args, "--out", str(b)], lambda: (b / "checkpoint").exists(), rng, env=env)
    resumed = _run([*args, "--out", str(b), "--resume"], env=env)
    assert resumed.returncode == 0, resumed.stderr
    wa = load_tensors(tmp_path / "a" / "weights.safetensors")
    wb = load_tensors(b / "weights.safetensors")
    assert all(np.array_equal(wa[k], wb[k]) for k in wa)
