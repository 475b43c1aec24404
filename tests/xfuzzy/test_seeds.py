"""The seeds table from run folders: means, spread and the worst seed, worked out by hand."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from reports.tables import seeds_markdown
from xfuzzy.pipeline import parse_seeds, seeds_summary


def _row(label: str, world: str, survived: int, followed: int, shares: list[float], cov05: float) -> dict:
    return {
        "label": label,
        "world": world,
        "trained_in": ["train", "train_cross"],
        "starts": 10,
        "survived": survived,
        "followed": followed,
        "mean": {"wall_distance_mean": 0.9, "contour_coverage": 0.95},
        "interpretability": {
            "steps": 1000,
            "strongest_rule_shares": shares,
            "coverage": {"0.1": 1.0, "0.5": cov05},
            "distinguishability": {"max": 0.7},
            "swing_rate_max": 0.02,
            "mean_abs_change_max": 0.05,
        },
    }


def _run(root: Path, seed: int, survived: int, shares: list[float]) -> Path:
    folder = root / f"seed{seed}"
    (folder / "eval").mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"seed": seed, "preset": {"name": "default"}}))
    table = [
        _row("hybrid FNN (multitask)", "train", 10, 10, shares, 0.6),
        _row("hybrid FNN (multitask)", "train_cross", 10, 9, shares, 0.4),
        _row("hybrid FNN (multitask)", "unseen_l", survived, survived, shares, 0.5),
    ]
    (folder / "eval" / "table.json").write_text(json.dumps(table))
    (folder / "summary.json").write_text(json.dumps({"total_s": 500.0 + seed}))
    return folder


def test_seeds_summary_by_hand(tmp_path: Path) -> None:
    a = _run(tmp_path, 0, 10, [0.9, 0.06, 0.04, 0.0])
    b = _run(tmp_path, 3, 6, [0.5, 0.3, 0.2, 0.0])
    s = seeds_summary([a, b])
    assert s["seeds"] == [0, 3] and s["total_s"] == [500.0, 503.0]
    row = next(r for r in s["rows"] if r["world"] == "unseen_l")
    assert row["survived"]["mean"] == pytest.approx(0.8) and row["survived"]["std"] == pytest.approx(0.2)
    assert row["survived"]["min"] == pytest.approx(0.6) and row["worst_seed"] == 3
    cross = next(r for r in s["rows"] if r["world"] == "train_cross")
    assert cross["followed"]["mean"] == pytest.approx(0.9)
    rules = s["rules"]["hybrid FNN (multitask)"]  # pooled over train and train_cross only
    assert rules["rules_owning"]["min"] == 2 and rules["rules_owning"]["max"] == 3
    assert rules["strongest_fires_0.5"]["mean"] == pytest.approx(0.5)
    text = seeds_markdown(s)
    assert "| hybrid FNN (multitask) | unseen_l | 80% +- 20% | 60% (seed 3) |" in text
    assert "at most 503 s" in text


def test_the_generated_worlds_rows_by_hand(tmp_path: Path) -> None:
    a, b = _run(tmp_path, 0, 10, [1.0, 0, 0, 0]), _run(tmp_path, 1, 10, [1.0, 0, 0, 0])
    for folder, per in ((a, [(2, 2, 0.9), (2, 1, 0.6)]), (b, [(1, 1, 0.5), (2, 2, 0.8)])):
        worlds = [
            {"world": f"random_{900000 + i}", "starts": 2, "survived": s, "followed": f, "block_coverage": c}
            for i, (s, f, c) in enumerate(per)
        ]
        row = {
            "worlds": 2,
            "starts": 4,
            "survived": sum(w["survived"] for w in worlds),
            "followed": sum(w["followed"] for w in worlds),
            "following_share": 0.95,
            "block_coverage": sum(w["block_coverage"] for w in worlds) / 2,
            "per_world": worlds,
        }
        (folder / "eval" / "generated.json").write_text(json.dumps({"lidar FNN": row}))
    (g,) = seeds_summary([a, b])["generated"]
    assert g["controller"] == "lidar FNN" and g["seeds"] == [0, 1]
    assert g["survived"]["mean"] == pytest.approx((4 / 4 + 3 / 4) / 2) and g["worst_seed"] == 1
    assert g["followed"]["mean"] == pytest.approx((3 / 4 + 3 / 4) / 2)
    assert g["block_coverage"]["mean"] == pytest.approx((0.75 + 0.65) / 2)
    assert g["worst_world"] == {"seed": 1, "world": "random_900000", "starts": 2, "survived": 1}
    text = seeds_markdown(seeds_summary([a, b]))
    assert "| lidar FNN | 88% +- 12% | 75% (seed 1) | 75% +- 0% | 95% | 0.70 | random_900000 (seed 1): 1/2 |" in text


def test_parse_seeds_refuses_what_is_not_a_seed_list() -> None:
    assert parse_seeds("0-2,5") == [0, 1, 2, 5]
    for bad in ("", "a", "3-1", "1,1", "-2"):
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(bad)
