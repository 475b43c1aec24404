"""The fuzzy rule base: the TSK controller, its linguistic labels, its export and its interpretability.

- :mod:`~xfuzzy.fuzzy.tsk`: :class:`TSK` (eqs. 1-3; its maths in :mod:`~xfuzzy.fuzzy.kernels`, the particle
  layout in :mod:`~xfuzzy.fuzzy.particles`);
- :mod:`~xfuzzy.fuzzy.names`: the variables' names (S1..Sn, steer) and the unclamped universe, once;
- :mod:`~xfuzzy.fuzzy.labels`: linguistic labels and the rule table;
- :mod:`~xfuzzy.fuzzy.export`: FuzzyLite ``.fll`` and MATLAB ``.fis`` written;
- :mod:`~xfuzzy.fuzzy.fll_read`: ``.fll`` read back;
- :mod:`~xfuzzy.fuzzy.interpretability`: coverage, rules owning decisions, distinguishability, chattering;
- :mod:`~xfuzzy.fuzzy.simplify`: dead rules dropped, near-identical terms merged, consequents refitted
  (its entry point, :func:`xfuzzy.fuzzy.simplify.simplify`, is reached through its module, whose name it has).

The names below are imported on first use (:func:`xfuzzy.lazy_exports`).
"""

# the imports under TYPE_CHECKING are for type checkers; __getattr__ gives the same names at run time
# ruff: noqa: F401

from __future__ import annotations

from typing import TYPE_CHECKING

from xfuzzy import lazy_exports

if TYPE_CHECKING:
    from xfuzzy.fuzzy.export import to_fis, to_fll
    from xfuzzy.fuzzy.fll_read import from_fll
    from xfuzzy.fuzzy.interpretability import (
        InterpretabilityReport,
        chattering,
        coverage,
        distinguishability,
        measure,
        rules_used,
    )
    from xfuzzy.fuzzy.labels import LabelScale, RuleTable, default_scale, rule_table, rules_text
    from xfuzzy.fuzzy.names import LEFT_SECTORS, SENTINEL_UNIVERSE
    from xfuzzy.fuzzy.particles import ParticleBounds, SearchBox, box_around, particle_length
    from xfuzzy.fuzzy.simplify import MERGE_JACCARD, Simplification, merge_terms, refit_consequents
    from xfuzzy.fuzzy.tsk import TSK, Inference, input_universe

#: Where each public name lives (tests/test_structure.py checks it against the imports above).
_EXPORTS: dict[str, tuple[str, ...]] = {
    "names": ("LEFT_SECTORS", "SENTINEL_UNIVERSE"),
    "tsk": ("TSK", "Inference", "input_universe"),
    "particles": ("ParticleBounds", "SearchBox", "box_around", "particle_length"),
    "labels": ("LabelScale", "RuleTable", "default_scale", "rule_table", "rules_text"),
    "export": ("to_fis", "to_fll"),
    "fll_read": ("from_fll",),
    "interpretability": (
        "InterpretabilityReport",
        "chattering",
        "coverage",
        "distinguishability",
        "measure",
        "rules_used",
    ),
    "simplify": ("MERGE_JACCARD", "Simplification", "merge_terms", "refit_consequents"),
}

__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
