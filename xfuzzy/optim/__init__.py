"""The optimiser: MO-VBPSO (multi-objective particle swarm with vibration), its archive and indicators.

- :mod:`~xfuzzy.optim.config`: :class:`PSOConfig`, its settings (import it from here: ``from xfuzzy.optim
  import PSOConfig``);
- :mod:`~xfuzzy.optim.movbpso`: :class:`MOVBPSO` (its operators in :mod:`~xfuzzy.optim.operators`, its state
  and checkpoints in :mod:`~xfuzzy.optim.state`);
- :mod:`~xfuzzy.optim.archive`: the crowding archive of non-dominated points;
- :mod:`~xfuzzy.optim.indicators`: normalisation and the s-metric (hypervolume).

The names below are imported on first use (:func:`xfuzzy.lazy_exports`).
"""

# the imports under TYPE_CHECKING are for type checkers; __getattr__ gives the same names at run time
# ruff: noqa: F401

from __future__ import annotations

from typing import TYPE_CHECKING

from xfuzzy import lazy_exports

if TYPE_CHECKING:
    from xfuzzy.optim.archive import Archive, crowding_distance, dominates
    from xfuzzy.optim.config import PSOConfig
    from xfuzzy.optim.indicators import REFERENCE_POINT, Normalization, s_metric
    from xfuzzy.optim.movbpso import MOVBPSO
    from xfuzzy.optim.operators import negated
    from xfuzzy.optim.state import GenerationInfo, History, PSOResult

#: Where each public name lives (tests/test_structure.py checks it against the imports above).
_EXPORTS: dict[str, tuple[str, ...]] = {
    "config": ("PSOConfig",),
    "movbpso": ("MOVBPSO",),
    "operators": ("negated",),
    "state": ("GenerationInfo", "History", "PSOResult"),
    "archive": ("Archive", "crowding_distance", "dominates"),
    "indicators": ("REFERENCE_POINT", "Normalization", "s_metric"),
}

__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
