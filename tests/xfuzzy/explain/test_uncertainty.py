"""The perturbation ensemble: its members are the frame and its perturbations, the band is the rules'
range over them, and the flag's figures match hand counts and scipy's Mann-Whitney U."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import mannwhitneyu

from xfuzzy.explain.uncertainty import (
    MEMBERS,
    PERTURBATIONS,
    disagreement,
    flag_quality,
    members_readings,
    perturbed,
    steering_band,
    uncertainty_sentence,
)
from xfuzzy.fuzzy.tsk import TSK


def test_the_members_are_the_frame_and_its_perturbations() -> None:
    frames = np.random.default_rng(0).integers(0, 256, (3, 8, 8, 3), dtype=np.uint8)
    stack = perturbed(frames)
    assert stack.shape == (MEMBERS, 3, 8, 8, 3) and PERTURBATIONS[0] == (1.0, 0, 0)
    np.testing.assert_array_equal(stack[0], frames)
    for k, (gain, dx, dy) in enumerate(PERTURBATIONS):
        if dx == 1:
            np.testing.assert_array_equal(stack[k][:, :, 1:], frames[:, :, :-1])
        if dx == -1:
            np.testing.assert_array_equal(stack[k][:, :, :-1], frames[:, :, 1:])
        if dy == 1:
            np.testing.assert_array_equal(stack[k][:, 1:], frames[:, :-1])
        if gain != 1.0:
            np.testing.assert_array_equal(stack[k], np.clip(frames.astype(np.float32) * gain, 0, 255).astype(np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        perturbed(frames.astype(np.float32))


def test_the_band_is_the_rules_range_over_the_members() -> None:
    tsk = TSK([[0.5, 1.5, 1.5, 1.5], [2.0, 1.5, 1.5, 1.5]], [[0.6, 5, 5, 5], [0.6, 5, 5, 5]], [-1.0, 1.0],
              input_range=(0.0, 3.0))  # fmt: skip
    frames = np.stack([np.full((4, 4, 3), v, np.uint8) for v in (40, 200)])

    def estimator(images: np.ndarray) -> np.ndarray:
        # S1 follows the brightness: the dark frame reads 1.25 m +- its perturbations, the bright one 0.2 m
        mean = images.reshape(len(images), -1).mean(axis=1)
        s1 = np.where(mean < 100, 1.25 + (mean - 40) / 40, 0.2)
        return np.column_stack([s1, np.full((len(images), 3), 1.5)])

    readings = members_readings(estimator, frames)
    assert readings.shape == (MEMBERS, 2, 4)
    band = steering_band(tsk, readings)
    steer = np.asarray(tsk.output(readings))
    np.testing.assert_array_equal(band["low"], steer.min(axis=0))
    np.testing.assert_array_equal(band["high"], steer.max(axis=0))
    np.testing.assert_array_equal(band["steer"], steer[0])
    assert band["unsure"].tolist() == [True, False]  # the dark frame's members cross the rules' boundary
    assert band["spread"][1].max() == 0.0


def test_flag_quality_by_hand_and_auc_as_scipys_mann_whitney() -> None:
    rng = np.random.default_rng(3)
    disagree = rng.uniform(size=200) < 0.3
    width = np.where(disagree, rng.uniform(0.2, 1.0, 200), rng.uniform(0.0, 0.5, 200)).round(2)  # ties too
    unsure = width > 0.4
    q = flag_quality(unsure, width, disagree)
    assert q["precision"] == pytest.approx(disagree[unsure].mean())
    assert q["recall"] == pytest.approx(unsure[disagree].mean())
    assert q["disagree_when_sure"] == pytest.approx(disagree[~unsure].mean())
    u = mannwhitneyu(width[disagree], width[~disagree]).statistic
    assert q["auc"] == pytest.approx(u / (disagree.sum() * (~disagree).sum()), abs=1e-12)
    assert f"AUC {q['auc']:.2f}" in uncertainty_sentence(q)
    empty = flag_quality(np.zeros(5, bool), np.zeros(5), np.zeros(5, bool))
    assert empty["precision"] is None and empty["auc"] is None and "too few" in uncertainty_sentence(empty)


def test_disagreement_is_the_in_out_call_or_the_rules_readings_apart() -> None:
    tsk = TSK([[1.0] * 4], [[1.0] * 4], [0.0], input_range=(0.0, 3.0))
    lidar = np.array([[1.0, 1.0, 10.0, 1.0]] * 3)
    cnn = np.array([[1.1, 1.0, 10.0, 1.0], [1.0, 1.0, 2.9, 1.0], [1.4, 1.0, 10.0, 1.0]])
    assert disagreement(tsk, cnn, lidar, 3.0).tolist() == [False, True, True]


def test_the_classifiers_doubt_is_scored_beside_the_ensemble() -> None:
    from xfuzzy.explain.uncertainty import MARGIN, classifier_doubt

    p = np.array([[0.99, 0.01, 0.9, 0.95], [0.55, 0.99, 0.99, 0.99], [np.nan] * 4])
    doubt = classifier_doubt(p)
    assert doubt[:2] == pytest.approx([0.1, 0.45]) and np.isnan(doubt[2])
    disagree = np.array([False, True, False])
    q = flag_quality(np.array([True, True, False]), np.array([0.1, 0.3, 0.0]), disagree)
    q["classifier"] = flag_quality(doubt[:2] > 0.5 - MARGIN, doubt[:2], disagree[:2])
    assert q["classifier"]["auc"] == 1.0
    assert "classifier's own doubt" in uncertainty_sentence(q) and "AUC 1.00" in uncertainty_sentence(q)
