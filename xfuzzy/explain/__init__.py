"""Explanations as data (paper, step 7, and the end-to-end decision): rendering is the report's job.

- :mod:`~xfuzzy.explain.saliency`: CNN occlusion (both heads) and SmoothGrad maps, sky rows excluded;
- :mod:`~xfuzzy.explain.faithfulness`: deletion curves, Captum's infidelity and sensitivity_max;
- :mod:`~xfuzzy.explain.chain`: the steering command attributed to the pixels through CNN -> eq. 9 ->
  TSK, its sensitivity to each distance and the smallest change that flips the turn;
- :mod:`~xfuzzy.explain.rules`: firing-strength traces, rule usage, the eq. 3 check, membership curves;
- :mod:`~xfuzzy.explain.timeline`: the decision timeline of a trajectory.
"""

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
    infidelity_scores,
    sensitivity_scores,
)
from xfuzzy.explain.jsonable import jsonable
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

__all__ = [
    "CNNOcclusion",
    "CNNSmoothGrad",
    "ChainExplanation",
    "ChainGradient",
    "ChainOcclusion",
    "ChainTrace",
    "DecisionSensitivity",
    "DecisionTimeline",
    "DeletionCurves",
    "FaithfulnessReport",
    "FiringTrace",
    "MembershipCurves",
    "RuleUsage",
    "SaliencyMaps",
    "SteeringChain",
    "WeightedSumCheck",
    "as_image_batch",
    "chain_trace",
    "check_weighted_sum",
    "decision_sensitivity",
    "decision_timeline",
    "deletion_curves",
    "evaluate_faithfulness",
    "firing_trace",
    "infidelity_scores",
    "jsonable",
    "membership_curves",
    "rule_usage",
    "sensitivity_scores",
    "sky_rows_from_camera",
    "sky_rows_from_images",
    "smallest_flip",
]
