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

- the network's input (float32, channels-last) lives in one buffer reused from call to call,
  filled from the uint8 frames in one conversion pass and one in-place division;
- the number of torch threads per pass follows :class:`ThreadPolicy` (``threads=`` or
  ``$XFUZZY_CNN_THREADS``): ``"auto"`` measures whether one thread or all cores run faster right
  now (with another busy process on a 2-core machine, all cores ran 4-6x slower than one) and
  keeps the faster; it is set for each pass and torch's own setting restored after it. Without
  either, torch's setting (all cores) is used, as before.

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
import os
import platform
import threading
import time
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
#: Passes of fewer images run on one thread under ``threads="auto"`` (and are not measured): at a
#: handful of images the threads' start and join cost more than they share (at batch 1-8, with a
#: trained Table I net on this project's 2-core machine, 2 threads ran up to 20x slower than 1).
MIN_PARALLEL_BATCH: Final = 16
#: Environment variable read by :class:`DistanceEstimator` when ``threads`` is not given:
#: ``auto``, a positive integer, or ``torch`` (leave torch's own setting, the default).
THREADS_ENV: Final = "XFUZZY_CNN_THREADS"


def usable_cpus() -> int:
    """CPUs this process may run on (``os.sched_getaffinity`` where the platform has it)."""
    if hasattr(os, "sched_getaffinity"):
        return max(len(os.sched_getaffinity(0)), 1)
    return max(os.cpu_count() or 1, 1)


class ThreadPolicy:
    """How many torch threads each forward pass of the control loop gets.

    Torch's OpenMP threads wait on each other at every layer, so when another busy process holds
    one of the cores, a pass split over all cores runs at the pace of the thread that waits for its
    core (measured on this project's 2-core machine: 2 threads ran 4-6x slower than 1 with one
    competing busy process, and about as fast as 1 without). ``"auto"`` therefore measures: it runs
    with one of the candidates (1 and all usable CPUs), and now and then runs one pass with the other
    and keeps whichever did more images per second; the probes back off (every ``probe_every``
    passes, doubling up to ``max_probe_every``) while the current choice keeps winning, and come back
    sooner when a pass runs far (3x) slower per image than the current choice's recent passes (the
    load changed). Passes of fewer than :data:`MIN_PARALLEL_BATCH` images always run on one thread.
    An integer fixes the count.

    The thread count is set around each pass and torch's own setting restored after it, so nothing
    outside the estimator's calls changes. The fp32 path may round the last bit differently at 1 and 2
    threads (the bf16 path gave identical outputs in the checks made), so a run whose thread count
    follows the load is not bit-reproducible on fp32: fix the count where that matters.

    Args:
        threads: ``"auto"``, a positive integer, or ``None`` (leave torch's setting alone).
        probe_every: passes between probes at first (and again after each switch).
        max_probe_every: most passes between probes (the interval doubles up to it).
    """

    def __init__(
        self, threads: int | str | None = "auto", *, probe_every: int = 16, max_probe_every: int = 512
    ) -> None:
        if threads is not None and threads != "auto" and not (isinstance(threads, int) and threads >= 1):
            raise ValueError(f"threads: expected 'auto', a positive integer or None, got {threads!r}")
        self.threads = threads
        cpus = usable_cpus()
        self.candidates: tuple[int, ...] = tuple(sorted({1, cpus})) if threads == "auto" else ()
        self.current = self.candidates[-1] if self.candidates else 0
        self.probe_every, self.max_probe_every = probe_every, max_probe_every
        self._interval, self._until_probe = probe_every, 3  # first probe right after a short warm-up
        self._recent: float | None = None  # seconds per image of the current choice, smoothed
        self._warm = False  # the first pass (thread start, oneDNN primitives) does not count
        self.probes = self.switches = 0

    @classmethod
    def from_env(cls) -> ThreadPolicy:
        """The policy ``$XFUZZY_CNN_THREADS`` names (unset or ``torch``: leave torch's setting)."""
        value = os.environ.get(THREADS_ENV, "").strip().lower()
        if value in ("", "torch"):
            return cls(None)
        if value == "auto":
            return cls("auto")
        try:
            n = int(value)
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"${THREADS_ENV}: expected 'auto', 'torch' or a positive integer, got {value!r}")
        return cls(n)

    def choose(self, images: int = MIN_PARALLEL_BATCH) -> int:
        """The thread count of the next pass of ``images`` images (0: leave torch's setting)."""
        if isinstance(self.threads, int):
            return self.threads
        if len(self.candidates) < 2:
            return self.current
        if images < MIN_PARALLEL_BATCH:
            return 1
        self._until_probe -= 1
        if self._until_probe <= 0 and self._recent is not None:
            return next(c for c in self.candidates if c != self.current)
        return self.current

    def record(self, threads: int, seconds: float, images: int) -> None:
        """Account a pass of ``images`` images that took ``seconds`` with ``threads`` threads."""
        if len(self.candidates) < 2 or images < MIN_PARALLEL_BATCH:
            return
        per = seconds / images
        if not self._warm:
            self._warm = True
            return
        if threads == self.current:
            if self._recent is not None and per > 3.0 * self._recent:
                self._until_probe = min(self._until_probe, self.probe_every)  # far slower than lately: look soon
                self._recent = per
            else:
                self._recent = per if self._recent is None else 0.7 * self._recent + 0.3 * per
            return
        self.probes += 1
        if self._recent is not None and per < 0.9 * self._recent:
            self.current, self._recent = threads, per
            self.switches += 1
            self._interval = self.probe_every
        else:
            self._interval = min(2 * self._interval, self.max_probe_every)
        self._until_probe = self._interval

    @contextmanager
    def applied(self, images: int) -> Iterator[None]:
        """Run the body (one forward pass of ``images`` images) with the chosen thread count."""
        threads = self.choose(images)
        before = torch.get_num_threads()
        if threads and threads != before:
            torch.set_num_threads(threads)
        t0 = time.perf_counter()
        try:
            yield
        finally:
            seconds = time.perf_counter() - t0
            if threads and threads != before:
                torch.set_num_threads(before)
            self.record(threads or before, seconds, images)


def configure_allocator(mmap_threshold: int = MMAP_THRESHOLD_BYTES, trim_threshold: int = TRIM_THRESHOLD_BYTES) -> bool:
    """Raise glibc's M_MMAP_THRESHOLD and M_TRIM_THRESHOLD (mallopt); return whether both were set.

    Call once per process, before the heavy work (the CLI does; importing xfuzzy never does). A no-op
    returning False where the C library is not glibc (macOS, musl, Windows).

    Args:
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


def bundle_precision(net: DistanceCNN, override: str | None = None) -> tuple[str, str | None]:
    """The arithmetic to run ``net`` in, and a note for the user where it is not the bundle's own.

    The bundle's ``inference`` precision (``model.json``), unless ``override`` ("fp32" or "bf16")
    says otherwise; a bf16 bundle on a CPU without native bf16 runs in fp32 (its numbers then
    differ from the bundle's own, and the note says so).
    """
    own = getattr(net, "inference", "fp32")
    wanted = override or own
    if wanted not in ("fp32", "bf16"):
        raise ValueError(f"precision: expected 'fp32' or 'bf16', got {wanted!r}")
    if wanted == "bf16" and not cpu_supports_bf16():
        return "fp32", f"this CPU has no native bf16: the CNN runs in fp32, not the bundle's {own}"
    if wanted != own:
        return wanted, f"the CNN runs in {wanted} (--precision), not the bundle's {own}"
    return wanted, None


#: The torch threads of every forward pass of :func:`estimator_for`: fp32 may round the last bit
#: differently at 1 and 2 threads, so the count is part of the arithmetic, fixed whatever the process set.
INFERENCE_THREADS = 2


def estimator_for(net: DistanceCNN, override: str | None = None) -> DistanceEstimator:
    """The control loop's estimator of ``net`` in the bundle's own arithmetic (:func:`bundle_precision`,
    on :data:`INFERENCE_THREADS` threads, an input buffer of exactly each batch's size): what every
    command drives a hybrid with, so that one bundle drives the same way, to the bit, everywhere."""
    return DistanceEstimator(net, precision=bundle_precision(net, override)[0], threads=INFERENCE_THREADS)


def _as_batch(images: np.ndarray, size: int) -> np.ndarray:
    images = np.asarray(images)
    if images.dtype != np.uint8 or images.ndim != 4 or images.shape[1:] != (size, size, 3):
        raise ValueError(f"images: expected uint8 (N, {size}, {size}, 3), got {images.dtype} {images.shape}")
    return images


class DistanceEstimator:
    """A trained distance CNN ready for the control loop: uint8 frames (N, H, W, 3) -> distances (N, 4).

    Args:
        model: a :class:`DistanceCNN` (or a cnn bundle folder to load).
        precision: ``"auto"`` (bf16 where the CPU supports it, else fp32), ``"fp32"`` or ``"bf16"``
            (an error where unsupported).
        channels_last: keep images and weights channels-last in memory (default True).
        threads: torch threads of each pass (:class:`ThreadPolicy`): ``"auto"`` (follow the load),
            a positive integer, or ``None`` (default): what ``$XFUZZY_CNN_THREADS`` says, and where
            that is unset, torch's own setting (all cores), as before.
    """

    def __init__(
        self,
        model: DistanceCNN | Path | str,
        *,
        precision: str = "auto",
        channels_last: bool = True,
        threads: int | str | None = None,
    ) -> None:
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
        self._input: torch.Tensor | None = None  # the reused input buffer of _tensor
        self._lock = threading.Lock()  # one pass at a time: the buffer is shared (xfuzzy explore serves threads)
        self.threads = ThreadPolicy.from_env() if threads is None else ThreadPolicy(threads)

    @property
    def cfg(self) -> CNNConfig:
        return self.model.cfg

    @property
    def path(self) -> str:
        """Which numeric path runs: ``"bf16-autocast"`` or ``"fp32"``, plus ``"+channels_last"``."""
        return ("bf16-autocast" if self.bf16 else "fp32") + ("+channels_last" if self.channels_last else "")

    def _tensor(self, images: np.ndarray) -> torch.Tensor:
        """The network's input (N, 3, H, W) float32 in [0, 1], in a buffer reused from call to call.

        One pass converts the uint8 frames (any strides) into the buffer and one divides in place: the
        same numbers as ``.float().div_(255.0)``, without a new image-sized tensor per call. Call
        inside :meth:`_mode` (the buffer is an inference tensor).
        """
        images = _as_batch(images, self.cfg.image_size)
        if not images.flags.writeable or min(images.strides) < 0:  # torch.from_numpy takes neither
            images = np.array(images, order="C")
        src = torch.from_numpy(images).permute(0, 3, 1, 2)
        n = src.shape[0]
        if self._input is None or self._input.shape[0] != max(n, 1):
            # exactly the batch's size: a slice of a larger buffer may take another kernel, so the numbers
            # would depend on the largest batch seen before
            fmt = torch.channels_last if self.channels_last else torch.contiguous_format
            self._input = torch.empty((max(n, 1), *src.shape[1:]), dtype=torch.float32, memory_format=fmt)
        x = self._input[:n]
        x.copy_(src)
        return x.div_(255.0)

    @contextmanager
    def _mode(self, images: int = 1) -> Iterator[None]:
        with (
            self.threads.applied(images),
            torch.inference_mode(),
            torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16),
        ):
            yield

    def heads(self, images: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Both heads as float32 numpy: regression (N, 4) m, in-range probability (N, 4) or None."""
        with self._lock, self._mode(len(images)):
            reg, logits = self.model(self._tensor(images))
        prob = torch.sigmoid(logits.float()).numpy() if logits is not None else None
        return reg.float().numpy(), prob

    def __call__(self, images: np.ndarray) -> np.ndarray:
        """Eq. 9 distances (N, 4) float32, m; the sentinel where a sector is out of range."""
        with self._lock, self._mode(len(images)):
            reg, logits = self.model(self._tensor(images))
        return combine_eq9(reg.float(), logits.float() if logits is not None else None, self.cfg).numpy()
