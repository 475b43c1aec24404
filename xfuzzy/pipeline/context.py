"""What the stages of one ``xfuzzy demo`` share (:class:`DemoRun`), apart from the stages themselves
(:mod:`xfuzzy.pipeline.demo`, :mod:`xfuzzy.pipeline.evaluation`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sim2d import World
from xfuzzy.pipeline.layout import RunLayout
from xfuzzy.pipeline.presets import Preset
from xfuzzy.progress import Progress


def _stage(log: Callable[[str], None], timings: dict[str, float], name: str) -> Callable[[], None]:
    t0 = time.perf_counter()
    log(f"[{name}] ...")

    def done() -> None:
        timings[name] = round(time.perf_counter() - t0, 1)
        log(f"[{name}] done in {timings[name]:.1f} s")

    return done


@dataclass
class DemoRun:
    """What the stages of one demo share: its folder, preset, seed, training worlds, progress, log and timings."""

    out: Path
    preset: Preset
    seed: int
    worlds: tuple[World, ...]
    progress: Progress[Any]
    log: Callable[[str], None]
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def layout(self) -> RunLayout:
        """The run folder's names."""
        return RunLayout(self.out)

    def stage(self, name: str) -> Callable[[], None]:
        """Log that stage ``name`` starts; the returned call logs it done and records its seconds."""
        return _stage(self.log, self.timings, name)
