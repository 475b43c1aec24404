"""The report's data on decisions: control surfaces, counterfactuals, the CNN's uncertainty and the
controller's sanity check, each from plain inputs (:mod:`xfuzzy.explain.report_data` assembles them).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim2d import Camera, SimConfig, World
from xfuzzy.explain.controller_sanity import controller_sanity
from xfuzzy.explain.counterfactual import Decider, counterfactual_lines, counterfactual_panels, counterfactuals
from xfuzzy.explain.saliency import sky_rows_from_camera
from xfuzzy.explain.surface import control_surface, important_pairs
from xfuzzy.explain.uncertainty import (
    MARGIN,
    MEMBERS,
    classifier_doubt,
    disagreement,
    flag_quality,
    members_readings,
    steering_band,
    uncertainty_sentence,
)
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.vision.models import DistanceCNN

#: Steps of the explained run the uncertainty's measurement reads (every UNCERTAINTY_EVERY-th, at most this many).
UNCERTAINTY_STEPS, UNCERTAINTY_EVERY = 300, 3
#: Decisions of the timeline whose counterfactuals the report shows (evenly spaced along it).
COUNTERFACTUAL_DECISIONS = 3


def uncertainty_data(
    driven: Decider,
    world: World,
    poses: np.ndarray,
    lidar: np.ndarray,
    frames: np.ndarray,
    net: DistanceCNN | None = None,
) -> dict[str, Any] | None:
    """A hybrid's perturbation ensemble (:mod:`xfuzzy.explain.uncertainty`): the band and flag of each
    timeline frame, and how well the flag picks out the run's steps where the CNN and the lidar disagree.

    Args:
        driven: the rules, the simulator settings and the CNN's estimator (None: a lidar controller).
        world: the explained world.
        poses: (T + 1, 3) the explained run's poses.
        lidar: (T, 4) the lidar's S1..S4 at its decisions.
        frames: the timeline's frames.
        net: the hybrid's CNN: its in-range classifier's doubt is scored too (a multi-task CNN).

    Returns:
        ``low``, ``high``, ``unsure`` per timeline frame, ``quality`` (:func:`flag_quality` on the run),
        ``sentence`` and ``members``; None for a lidar controller.
    """
    if driven.estimator is None:
        return None
    tsk = driven.controller
    at = steering_band(tsk, members_readings(driven.estimator, frames))
    steps = np.arange(0, len(lidar), UNCERTAINTY_EVERY)[:UNCERTAINTY_STEPS]
    shown = Camera(world, driven.sim.camera).render(poses[steps])
    readings = members_readings(driven.estimator, shown)
    band = steering_band(tsk, readings)
    disagree = disagreement(tsk, readings[0], lidar[steps], driven.sim.lidar.max_range)
    quality = flag_quality(band["unsure"], band["high"] - band["low"], disagree)
    if net is not None and net.cfg.multitask:
        from xfuzzy.explain.chain import chain_trace

        doubt = classifier_doubt(chain_trace(net, tsk, shown).in_range_probability)
        quality["classifier"] = flag_quality(doubt > 0.5 - MARGIN, doubt, disagree)
    return {
        "low": at["low"],
        "high": at["high"],
        "unsure": at["unsure"],
        "quality": quality,
        "sentence": uncertainty_sentence(quality),
        "members": MEMBERS,
    }


def sanity_data(
    tsk: TSK, inputs: np.ndarray, net: DistanceCNN | None, frames: np.ndarray, world: World, sim: SimConfig
) -> dict[str, Any]:
    """The sanity check of the whole controller on the timeline's decisions (:mod:`xfuzzy.explain.controller_sanity`).

    Args:
        tsk: the rules.
        inputs: (T, n) the decisions' inputs.
        net: a hybrid's CNN, or None.
        frames: the decisions' frames.
        world: the explained world.
        sim: its simulator settings (the camera).

    Returns:
        :func:`xfuzzy.explain.controller_sanity.controller_sanity`'s dict.
    """
    sky = sky_rows_from_camera(Camera(world, sim.camera)) if net is not None else None
    return controller_sanity(tsk, inputs, net=net, frames=frames, sky=sky)


def counterfactuals_data(driven: Decider, world: World, poses: np.ndarray, picks: np.ndarray) -> list[dict[str, Any]]:
    """The counterfactuals (:mod:`xfuzzy.explain.counterfactual`) of a few decisions of the timeline.

    Args:
        driven: the rules, the simulator settings and a hybrid's estimator.
        world: the explained world.
        poses: (T + 1, 3) the explained run's poses.
        picks: the timeline's steps.

    Returns:
        Per chosen decision: its ``step``, ``pose``, the four searches' results (``found``), their
        ``lines`` and the figure's ``panels``.
    """
    chosen = np.unique(np.linspace(0, len(picks) - 1, COUNTERFACTUAL_DECISIONS).round().astype(int))
    out = []
    for k in chosen:
        step = int(picks[k])
        pose = poses[step]
        found = counterfactuals(driven, world, pose)
        out.append(
            {
                "step": step,
                "pose": pose.tolist(),
                "found": found,
                "lines": counterfactual_lines(found),
                "panels": counterfactual_panels(driven, world, pose, found),
            }
        )
    return out


def surfaces_data(tsk: TSK, visited: np.ndarray | None, where: str | None, pairs: int = 2) -> dict[str, Any]:
    """The control surfaces of the ``pairs`` input pairs the steering is most sensitive to on the visited
    states, the other inputs held at their medians, the visited states on top (:mod:`xfuzzy.explain.surface`).

    Args:
        tsk: the rules.
        visited: (B, n) the visited states, or None.
        where: what those states were, in words.
        pairs: how many surfaces.

    Returns:
        ``where`` and ``surfaces`` (each :meth:`xfuzzy.explain.surface.Surface.to_dict`).
    """
    states = np.zeros((0, tsk.n_inputs)) if visited is None else np.asarray(visited)
    chosen = important_pairs(tsk, states, k=pairs)
    drawn = [control_surface(tsk, a, b, "visited", visited=states).to_dict() for a, b in chosen]
    return {"where": where, "surfaces": drawn}
