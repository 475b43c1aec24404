"""Closing the loop: objectives, rollouts, training the FNN, the hybrid controller, evaluation.

- :mod:`~xfuzzy.control.objectives`: eqs. 10-12 and the interpretability pressure;
- :mod:`~xfuzzy.control.rollout`: many controllers driven at once (:class:`RolloutConfig`);
- :mod:`~xfuzzy.control.train`: :func:`train_fnn` (:class:`FNNTrainConfig`); :mod:`~xfuzzy.control.selection`:
  picking the controller and training on until one is verified;
- :mod:`~xfuzzy.control.hybrid`: :class:`HybridController` and its bundle kind;
- :mod:`~xfuzzy.control.evaluate`: :class:`EvalConfig` in, :class:`EvaluationSummary` out;
- :mod:`~xfuzzy.control.on_policy`: a CNN's inputs against the lidar on the steps it drove;
  :mod:`~xfuzzy.control.following`: wall following measured; :mod:`~xfuzzy.control.generated`: the
  evaluation in generated worlds;
- :mod:`~xfuzzy.control.simplify`: a simplified rule base checked in the closed loop;
- :mod:`~xfuzzy.control.distributed`: rollouts and sweeps on a Dask cluster.

``evaluate``, ``rollout`` and ``simplify`` are reached through their modules, whose names they have.
The names below are imported on first use (:func:`xfuzzy.lazy_exports`): importing the package
imports no torch.
"""

# the imports under TYPE_CHECKING are for type checkers; __getattr__ gives the same names at run time
# ruff: noqa: F401

from __future__ import annotations

from typing import TYPE_CHECKING

from xfuzzy import lazy_exports

if TYPE_CHECKING:
    from xfuzzy.control.distributed import DistributedProblem, SourceSpec, connect, sweep
    from xfuzzy.control.evaluate import HELD_OUT_SEED_OFFSET, EvalConfig, EvaluationSummary, write_evaluation
    from xfuzzy.control.following import FOLLOWING_BAND, contour_coverage, following_share
    from xfuzzy.control.generated import EVALUATION_SEED, evaluate_generated, evaluation_worlds
    from xfuzzy.control.hybrid import CNNInput, HybridController
    from xfuzzy.control.objectives import InterpretabilityPressure, ObjectiveConfig
    from xfuzzy.control.rollout import InputSource, LidarInput, RolloutConfig, RolloutResult, WallFollowProblem
    from xfuzzy.control.selection import SELECTION_RULE, select_controller, unverified_warning
    from xfuzzy.control.simplify import ClosedLoopCheck, check_simplified, save_simplified
    from xfuzzy.control.train import INPUT_MODES, OBJECTIVE_NAMES, FNNTrainConfig, train_fnn

#: Where each public name lives (tests/test_structure.py checks it against the imports above).
_EXPORTS: dict[str, tuple[str, ...]] = {
    "objectives": ("InterpretabilityPressure", "ObjectiveConfig"),
    "rollout": ("InputSource", "LidarInput", "RolloutConfig", "RolloutResult", "WallFollowProblem"),
    "train": ("INPUT_MODES", "OBJECTIVE_NAMES", "FNNTrainConfig", "train_fnn"),
    "selection": ("SELECTION_RULE", "select_controller", "unverified_warning"),
    "hybrid": ("CNNInput", "HybridController"),
    "evaluate": ("HELD_OUT_SEED_OFFSET", "EvalConfig", "EvaluationSummary", "write_evaluation"),
    "following": ("FOLLOWING_BAND", "contour_coverage", "following_share"),
    "generated": ("EVALUATION_SEED", "evaluate_generated", "evaluation_worlds"),
    "simplify": ("ClosedLoopCheck", "check_simplified", "save_simplified"),
    "distributed": ("DistributedProblem", "SourceSpec", "connect", "sweep"),
}

__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
