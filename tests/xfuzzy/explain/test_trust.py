"""The report's ground-truth check of the saliency methods (xfuzzy.explain.trust) and its presentation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from reports.vision import trust_sentence, truth_section
from sim2d import Camera, CameraConfig, load_world
from xfuzzy.explain.groundtruth import frame_masks
from xfuzzy.explain.saliency import sky_rows_from_camera
from xfuzzy.explain.trust import figure_picks, flagged, spread_indices, truth_data
from xfuzzy.vision.models import CNNConfig, DistanceCNN


@pytest.fixture(scope="module")
def scene() -> dict:
    world = load_world("train")
    poses = np.array([[1.0, 1.0, 0.0], [2.0, 1.2, 0.4], [3.0, 2.0, 1.2], [1.5, 3.0, -0.5], [6.5, 7.4, 0.0]])
    camera = Camera(world)
    net = DistanceCNN(CNNConfig(filters=8, hidden=32), generator=torch.Generator().manual_seed(0))
    images = camera.render(poses)
    sky = sky_rows_from_camera(camera)
    data = truth_data(
        {"tiny": net}, images, poses, world, CameraConfig(), sky, ["saliency", "gradcam"], randomisation_frames=2
    )
    return {"world": world, "poses": poses, "images": images, "sky": sky, "data": data}


def test_rows_cover_every_method_and_head_with_scores_over_the_masked_sectors(scene: dict) -> None:
    data = scene["data"]
    masks = frame_masks([scene["world"]], scene["poses"], CameraConfig())
    assert data["sectors_with_mask"] == int(masks["has_mask"].sum()) > 0
    assert [(r["method"], r["head"]) for r in data["rows"]] == [
        ("saliency", "regression"),
        ("saliency", "classification"),
        ("gradcam", "regression"),
        ("gradcam", "classification"),
    ]
    for r in data["rows"]:
        for kind in ("face", "foot"):
            for metric in ("mass", "rank", "pointing"):
                s = r["scores"][kind][metric]
                # every (frame, masked sector) pair once, less those where the map has no relevance at all
                assert s["n"] <= data["sectors_with_mask"]
                assert s["n"] == data["sectors_with_mask"] or r["method"] == "gradcam"
                assert 0 <= s["mean"] <= 1 and s["std"] >= 0
        random_mass = data["baselines"]["random"]["face"]["mass"]["mean"]
        assert r["mass_ratio"] == pytest.approx(r["scores"]["face"]["mass"]["mean"] / random_mass)
        rand = r["randomisation"]
        assert rand["mean"][0] == 1.0 and len(rand["mean"]) == len(data["steps"]) == 7  # trained + 6 steps
        assert rand["flagged"] == (rand["final"] > data["flag_threshold"])
    assert data["randomisation_frames"] == 2


def test_uniform_map_scores_the_masks_share_of_the_pixels(scene: dict) -> None:
    data, sky = scene["data"], scene["sky"]
    masks = frame_masks([scene["world"]], scene["poses"], CameraConfig())
    has = masks["has_mask"]
    share = masks["face"][:, :, ~sky].mean(axis=(2, 3))[has]  # per (frame, masked sector)
    uni = data["baselines"]["uniform"]["face"]
    for metric in ("mass", "rank", "pointing"):
        assert uni[metric]["mean"] == pytest.approx(share.mean(), rel=1e-9)
    assert data["mask_share"] == pytest.approx(share.mean(), rel=1e-9)
    assert data["baselines"]["random"]["face"]["mass"]["mean"] == pytest.approx(share.mean(), abs=0.03)


def test_figure_data_shows_masked_sectors_of_frames_spread_over_the_run(scene: dict) -> None:
    (fig,) = scene["data"]["figures"]
    masks = frame_masks([scene["world"]], scene["poses"], CameraConfig())
    frames = [i for i, _ in fig["picks"]]
    assert len(frames) == 3 and len(set(frames)) == 3
    for j, (i, sector) in enumerate(fig["picks"]):
        k = int(sector[1]) - 1
        assert masks["has_mask"][i, k]
        np.testing.assert_array_equal(fig["face"][j], masks["face"][i, k])
        np.testing.assert_array_equal(fig["images"][j], scene["images"][i])
    assert [(m, h) for m, h, _ in fig["columns"]] == [(r["method"], r["head"]) for r in scene["data"]["rows"]]
    for _, _, values in fig["columns"]:
        assert values.shape == (3, 64, 64) and np.isnan(values[:, scene["sky"]]).all()


def test_spread_and_picks() -> None:
    assert spread_indices(20, 5).tolist() == [0, 5, 10, 14, 19]
    assert spread_indices(3, 0).tolist() == []
    has = np.zeros((6, 4), dtype=bool)
    has[1, 2] = has[3, 0] = has[3, 1] = has[5, 3] = True
    assert figure_picks(has, 2) == [(1, 2), (5, 3)]
    assert figure_picks(has, 5) == [(1, 2), (3, 1), (5, 3)]  # only frames with a mask; S2 when the turn is S2


def _row(ratio: float, final: float, head: str = "classification") -> dict:
    mass = 0.1 * ratio
    summary = {"mean": mass, "std": 0.05, "n": 10}
    return {
        "cnn": "multitask",
        "method": "ig",
        "title": "Integrated Gradients",
        "head": head,
        "scores": {k: {m: summary for m in ("mass", "rank", "pointing")} for k in ("face", "foot")},
        "mass_ratio": ratio,
        "randomisation": {
            "steps": ["trained", "heads"],
            "mean": [1.0, final],
            "std": [0, 0.1],
            "final": final,
            "flagged": final > 0.5,
        },
    }


def test_the_sentence_follows_the_numbers() -> None:
    trusted = trust_sentence([_row(3.9, 0.05)], 0.1, 0.1, 0.5)
    assert "trust it here" in trusted and "3.9x" in trusted and "39%" in trusted
    copied = trust_sentence([_row(3.9, 0.8)], 0.1, 0.1, 0.5)
    assert "rho = 0.80" in copied and "do not trust" in copied and "trust it here to point" not in copied
    partly = trust_sentence([_row(2.0, 0.1)], 0.1, 0.1, 0.5)
    assert "with care" in partly
    chance = trust_sentence([_row(1.0, 0.1), _row(1.1, 0.2, "regression")], 0.1, 0.1, 0.5)
    assert "does not find" in chance and "regression head" in chance and "classification head" in chance
    mixed = trust_sentence([_row(3.5, 0.1), _row(1.0, 0.1, "regression")], 0.1, 0.1, 0.5)
    assert "evidence the classification head uses" in mixed


def test_truth_section_table_flags_and_figures(scene: dict, tmp_path: Path) -> None:
    data = dict(scene["data"])
    data["rows"] = [dict(r) for r in data["rows"]]
    data["rows"][0]["randomisation"] = {**data["rows"][0]["randomisation"], "final": 0.9, "flagged": True}
    assets: dict = {}
    sec = truth_section(data, int(scene["sky"].sum()), assets, tmp_path)
    assert len(sec["rows"]) == len(data["rows"]) + 2
    assert [r[1] for r in sec["rows"][-2:]] == ["random map", "uniform map"]
    assert all(len(r) == len(sec["header"]) for r in sec["rows"])
    assert "flagged" in sec["rows"][0][-2] and "flagged" not in sec["rows"][1][-2]
    assert len(sec["warnings"]) == 1 and "0.90" in sec["warnings"][0]
    assert [s["method"] for s in sec["sentences"]] == ["saliency", "gradcam"]  # one per method (one CNN)
    assert set(assets) == {"truth_tiny.png", "randomisation.png"}
    assert all(Path(p).read_bytes().startswith(b"\x89PNG") for p in assets.values())
    assert flagged(data) == [("tiny", "saliency", "regression")]
