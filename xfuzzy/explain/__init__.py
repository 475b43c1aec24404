"""Explanations as data (paper, step 7, and the end-to-end decision): rendering is the report's job.

- :mod:`~xfuzzy.explain.load`: the one loader of a saved controller (:func:`load_controller`);
- :mod:`~xfuzzy.explain.saliency`: CNN occlusion (both heads) and SmoothGrad maps, sky rows excluded;
- :mod:`~xfuzzy.explain.attribution`: the other saliency methods and the one registry of them;
- :mod:`~xfuzzy.explain.faithfulness`: deletion curves and the report of all three scores;
- :mod:`~xfuzzy.explain.captum_metrics`: Captum's infidelity and sensitivity_max, seeded;
- :mod:`~xfuzzy.explain.chain`: the steering command attributed to the pixels through CNN -> eq. 9 ->
  TSK, its sensitivity to each distance and the smallest change that flips the turn;
- :mod:`~xfuzzy.explain.rules`: firing-strength traces, rule usage, the eq. 3 check, membership curves;
- :mod:`~xfuzzy.explain.timeline`: the decision timeline of a trajectory;
- :mod:`~xfuzzy.explain.report_data`: the report's explanation data of a controller and its CNNs;
- :mod:`~xfuzzy.explain.run`: a whole bundle or run folder explained (:func:`explanation`, plain
  data) and written as a report (:func:`explain`, through :mod:`reports`).

The names below are imported on first use (PEP 562), so that loading a controller
(:mod:`~xfuzzy.explain.load`) imports neither torch nor captum.
"""

# the imports under TYPE_CHECKING are for type checkers; __getattr__ re-exports the same names
# ruff: noqa: F401

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from xfuzzy.explain.jsonable import jsonable  # light, and it shares its module's name: bound here at once

if TYPE_CHECKING:
    from xfuzzy.explain.captum_metrics import infidelity_scores, sensitivity_scores
    from xfuzzy.explain.chain import (
        ChainExplanation,
        ChainGradient,
        ChainOcclusion,
        ChainTrace,
        DecisionSensitivity,
        SteeringChain,
        chain_trace,
        decision_sensitivity,
        smallest_flip,
    )
    from xfuzzy.explain.faithfulness import (
        DeletionCurves,
        FaithfulnessReport,
        deletion_curves,
        evaluate_faithfulness,
    )
    from xfuzzy.explain.load import LoadedController, load_controller
    from xfuzzy.explain.rules import (
        FiringTrace,
        MembershipCurves,
        RuleUsage,
        WeightedSumCheck,
        check_weighted_sum,
        firing_trace,
        membership_curves,
        rule_usage,
    )
    from xfuzzy.explain.saliency import (
        CNNOcclusion,
        CNNSmoothGrad,
        SaliencyMaps,
        as_image_batch,
        sky_rows_from_camera,
        sky_rows_from_images,
    )
    from xfuzzy.explain.timeline import DecisionTimeline, decision_timeline

#: Where each public name lives (module of this package; tests/xfuzzy/explain/test_load.py checks that it
#: names what the imports above import).
_HOMES: dict[str, str] = {
    **dict.fromkeys(
        (
            "ChainExplanation",
            "ChainGradient",
            "ChainOcclusion",
            "ChainTrace",
            "DecisionSensitivity",
            "SteeringChain",
            "chain_trace",
            "decision_sensitivity",
            "smallest_flip",
        ),
        "chain",
    ),
    **dict.fromkeys(
        (
            "DeletionCurves",
            "FaithfulnessReport",
            "deletion_curves",
            "evaluate_faithfulness",
        ),
        "faithfulness",
    ),
    **dict.fromkeys(("infidelity_scores", "sensitivity_scores"), "captum_metrics"),
    "LoadedController": "load",
    "load_controller": "load",
    **dict.fromkeys(
        (
            "FiringTrace",
            "MembershipCurves",
            "RuleUsage",
            "WeightedSumCheck",
            "check_weighted_sum",
            "firing_trace",
            "membership_curves",
            "rule_usage",
        ),
        "rules",
    ),
    **dict.fromkeys(
        (
            "CNNOcclusion",
            "CNNSmoothGrad",
            "SaliencyMaps",
            "as_image_batch",
            "sky_rows_from_camera",
            "sky_rows_from_images",
        ),
        "saliency",
    ),
    "DecisionTimeline": "timeline",
    "decision_timeline": "timeline",
}

__all__ = sorted([*_HOMES, "jsonable"])


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'xfuzzy.explain' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"xfuzzy.explain.{home}"), name)
    globals()[name] = value  # the next look-up is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
