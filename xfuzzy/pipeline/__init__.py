"""``xfuzzy demo``: the whole method from nothing into one run folder, and what it is made of.

- :mod:`~xfuzzy.pipeline.demo`: :func:`run_demo`, every stage in order (the evaluation stages in
  :mod:`~xfuzzy.pipeline.evaluation`, what they share in :mod:`~xfuzzy.pipeline.context`);
- :mod:`~xfuzzy.pipeline.presets`: :class:`Preset`, the size of every stage (``quick``, ``default``,
  ``full``, ``paper`` in :data:`PRESETS`), the training and unseen worlds;
- :mod:`~xfuzzy.pipeline.layout`: :class:`RunLayout`, every name inside a run folder;
- :mod:`~xfuzzy.pipeline.seeds`: the demo over several seeds summarised (:func:`seeds_summary`).

The names below are imported on first use (:func:`xfuzzy.lazy_exports`): the presets and the run
folder's names import no torch.
"""

# the imports under TYPE_CHECKING are for type checkers; __getattr__ gives the same names at run time
# ruff: noqa: F401

from __future__ import annotations

from typing import TYPE_CHECKING

from xfuzzy import lazy_exports

if TYPE_CHECKING:
    from xfuzzy.pipeline.demo import AGGREGATE_SEED_OFFSET, run_demo
    from xfuzzy.pipeline.layout import CONTROLLER_STAGES, RunLayout, StageLayout
    from xfuzzy.pipeline.presets import (
        PRESETS,
        TRAIN_WORLDS,
        UNSEEN,
        FNNStage,
        Preset,
        preset_by_name,
    )
    from xfuzzy.pipeline.seeds import parse_seeds, seeds_summary

#: Where each public name lives (tests/test_structure.py checks it against the imports above).
_EXPORTS: dict[str, tuple[str, ...]] = {
    "demo": ("AGGREGATE_SEED_OFFSET", "run_demo"),
    "layout": ("CONTROLLER_STAGES", "RunLayout", "StageLayout"),
    "presets": (
        "PRESETS",
        "TRAIN_WORLDS",
        "UNSEEN",
        "FNNStage",
        "Preset",
        "preset_by_name",
    ),
    "seeds": ("parse_seeds", "seeds_summary"),
}

__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
