"""The report's rows and summary line of the generated worlds, from eval/generated.json's form."""

from __future__ import annotations

from reports.evaluation import generated_lines, generated_rows

ROW = {
    "worlds": 20,
    "starts": 40,
    "survived": 37,
    "followed": 30,
    "following_share": 0.934,
    "block_coverage": 0.812,
    "worst_world": {"world": "random_900013", "starts": 2, "survived": 0, "block_coverage": 0.25},
    "per_world": [],
}


def test_one_row_per_controller_and_a_line_for_the_explained_one() -> None:
    rows = generated_rows({"lidar FNN": ROW, "hybrid FNN (multitask)": {**ROW, "following_share": None}})
    assert rows[0] == ["lidar FNN", "20", "37/40", "30/40", "93%", "0.81", "random_900013: 0/2 survived"]
    assert rows[1][4] == "n/a"  # no run survived: no following share
    (line,) = generated_lines("lidar FNN", {"lidar FNN": ROW})
    assert "survived 37 of 40 starts" in line and "followed the wall on 30" in line and "random_900013 (0/2)" in line
    assert generated_lines("hybrid FNN (multitask)", {"lidar FNN": ROW}) == []
    (line,) = generated_lines("lidar FNN, simplified", {"lidar FNN": ROW})  # only the full one was driven there
    assert line.startswith("In 20 generated worlds its full rule base never saw")
    assert generated_lines(None, {}) == []
