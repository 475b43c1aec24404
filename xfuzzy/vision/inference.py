"""The fast path of the distance CNN: uint8 camera frames in, eq. 9 distances out, with the project's settings.

:class:`DistanceEstimator` wraps a trained :class:`~xfuzzy.vision.models.DistanceCNN` for the
control loop (one batch of N robot images per control step):

- ``torch.inference_mode`` (no autograd bookkeeping);
- channels-last memory for the images and the weights (the layout oneDNN's convolutions want);
- ``torch.autocast("cpu", dtype=torch.bfloat16)`` only where the CPU has native bf16 arithmetic
  (AVX-512 BF16 or AMX, see :func:`cpu_supports_bf16`), otherwise fp32; :attr:`DistanceEstimator.path`
  says which ran. Measured with ``benchmarks/bench_cnn.py --bundle ... --dataset ...`` on the test
  split of the default data set (2040 frames, 8160 sector readings) for four trained models, the
  bf16 eq. 9 output takes the same in/out decision as fp32 on >= 0.99988 of the readings (target
  0.999) and differs by at most 0.034 m where both say "in range" (target 0.05 m), so ``"auto"``
  picks bf16 where the CPU supports it. At batch 32 on one thread of this project's Xeon (AVX-512
  BF16, AMX) the fast path ran 5.6-6.2x the plain eager fp32 default (about 6.3k against 1.1k
  images/s).

The glibc allocator setting (:func:`configure_allocator`) is process-wide, so it is not applied on
import: the CLI calls it once at start-up. Without it glibc returns the large activation buffers to
the kernel after every forward pass and page-faults them back in on the next one.

>>> est = DistanceEstimator(DistanceCNN(CNNConfig(image_size=16)), precision="fp32")
>>> est(np.zeros((2, 16, 16, 3), dtype=np.uint8)).shape, est.path
((2, 4), 'fp32+channels_last')
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform
from collections.abc import Iterator
from contextlib import contextmanager
from functools import cache
from pathlib import Path
from typing import Final

import numpy as np
import torch

from xfuzzy.bundle import load_bundle
from xfuzzy.vision.models import CNNConfig, DistanceCNN, combine_eq9

#: mallopt parameter numbers from glibc's malloc.h.
M_TRIM_THRESHOLD: Final = -1
M_MMAP_THRESHOLD: Final = -3
#: The largest mmap threshold glibc accepts on 64-bit (HEAP_MAX / 2 = 32 MiB): blocks below it come
#: from the heap and are reused, and a trim threshold far above it keeps the heap from shrinking.
MMAP_THRESHOLD_BYTES: Final = 32 * 1024 * 1024
TRIM_THRESHOLD_BYTES: Final = 1024 * 1024 * 1024
PRECISIONS: Final = ("auto", "fp32", "bf16")


def configure_allocator(mmap_threshold: int = MMAP_THRESHOLD_BYTES, trim_threshold: int = TRIM_THRESHOLD_BYTES) -> bool:
    """Raise glibc's M_MMAP_THRESHOLD and M_TRIM_THRESHOLD (mallopt); return whether both were set.

    Call once per process, before the heavy work (the CLI does; importing xfuzzy never does). A no-op
    returning False where the C library is not glibc (macOS, musl, Windows).

    Arguments:
        mmap_threshold: bytes; allocations below this come from the reusable heap (default 32 MiB,
            glibc's maximum on 64-bit).
        trim_threshold: bytes of free heap top kept before memory is returned (default 1 GiB).
    """
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    name = ctypes.util.find_library("c") or "libc.so.6"
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    ok_mmap = mallopt(M_MMAP_THRESHOLD, int(mmap_threshold)) == 1
    ok_trim = mallopt(M_TRIM_THRESHOLD, int(trim_threshold)) == 1
    return ok_mmap and ok_trim


@cache
def cpu_supports_bf16() -> bool:
    """Whether this CPU does bf16 arithmetic natively (AVX-512 BF16 or AMX-BF16) and oneDNN can use it."""
    capability = torch.backends.cpu.get_cpu_capability().upper()
    flags: set[str] = set()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text(encoding="utf-8", errors="replace").splitlines():
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    native = bool({"avx512_bf16", "amx_bf16"} & flags) or "AMX" in capability or "BF16" in capability
    return native and torch.backends.mkldnn.is_available()


def _as_batch(images: np.ndarray, size: int) -> np.ndarray:
    images = np.asarray(images)
    if images.dtype != np.uint8 or images.ndim != 4 or images.shape[1:] != (size, size, 3):
        raise ValueError(f"images: expected uint8 (N, {size}, {size}, 3), got {images.dtype} {images.shape}")
    return images


class DistanceEstimator:
    """A trained distance CNN ready for the control loop: uint8 frames (N, H, W, 3) -> distances (N, 4).

    Arguments:
        model: a :class:`DistanceCNN` (or a cnn bundle folder to load).
        precision: ``"auto"`` (bf16 where the CPU supports it, else fp32), ``"fp32"`` or ``"bf16"``
            (an error where unsupported).
        channels_last: keep images and weights channels-last in memory (default True).
    """

    def __init__(self, model: DistanceCNN | Path | str, *, precision: str = "auto", channels_last: bool = True) -> None:
        net = load_bundle(model, kind="cnn") if isinstance(model, Path | str) else model
        if not isinstance(net, DistanceCNN):
            raise TypeError(f"model: expected a DistanceCNN or a cnn bundle folder, got {type(net).__name__}")
        if precision not in PRECISIONS:
            raise ValueError(f"precision: expected one of {PRECISIONS}, got {precision!r}")
        if precision == "bf16" and not cpu_supports_bf16():
            raise ValueError("precision: 'bf16' needs a CPU with AVX-512 BF16 or AMX; use 'auto' or 'fp32'")
        self.bf16 = precision == "bf16" or (precision == "auto" and cpu_supports_bf16())
        self.channels_last = channels_last
        # A private copy: the caller's model keeps its memory layout and mode.
        self.model = DistanceCNN(net.cfg)
        self.model.load_state_dict(net.state_dict())
        self.model.camera = net.camera
        self.model.eval()
        if channels_last:
            self.model.channels_last()

    @property
    def cfg(self) -> CNNConfig:
        return self.model.cfg

    @property
    def path(self) -> str:
        """Which numeric path runs: ``"bf16-autocast"`` or ``"fp32"``, plus ``"+channels_last"``."""
        return ("bf16-autocast" if self.bf16 else "fp32") + ("+channels_last" if self.channels_last else "")

    def _tensor(self, images: np.ndarray) -> torch.Tensor:
        x = torch.from_numpy(np.ascontiguousarray(_as_batch(images, self.cfg.image_size)))
        x = x.permute(0, 3, 1, 2).float().div_(255.0)  # (N, 3, H, W), channels-last in memory
        return x if self.channels_last else x.contiguous()

    @contextmanager
    def _mode(self) -> Iterator[None]:
        with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
            yield

    def heads(self, images: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Both heads as float32 numpy: regression (N, 4) m, in-range probability (N, 4) or None."""
        with self._mode():
            reg, logits = self.model(self._tensor(images))
        prob = torch.sigmoid(logits.float()).numpy() if logits is not None else None
        return reg.float().numpy(), prob

    def __call__(self, images: np.ndarray) -> np.ndarray:
        """Eq. 9 distances (N, 4) float32, m; the sentinel where a sector is out of range."""
        with self._mode():
            reg, logits = self.model(self._tensor(images))
        return combine_eq9(reg.float(), logits.float() if logits is not None else None, self.cfg).numpy()
