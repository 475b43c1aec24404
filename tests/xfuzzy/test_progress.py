"""``progress=`` means the same in every long call: True a bar, a callable gets each step's report."""

from sim2d import load_world
from xfuzzy.control.rollout import RolloutConfig
from xfuzzy.control.train import FNNTrainConfig, train_fnn
from xfuzzy.optim import PSOConfig
from xfuzzy.vision.dataset import collect_dataset
from xfuzzy.vision.driving import CollectSettings


def test_collect_reports_the_frames_so_far(tmp_path):
    seen: list[int] = []
    settings = CollectSettings(robots=4, episode_steps=40)
    collect_dataset("train", 60, tmp_path / "d", seed=0, settings=settings, progress=seen.append)
    assert seen == sorted(seen) and seen[-1] == 60


def test_train_fnn_takes_a_bar_or_a_callable(tmp_path):
    cfg = FNNTrainConfig(pso=PSOConfig(n_particles=4, n_generations=2), rollout=RolloutConfig(max_steps=20))
    generations: list[int] = []
    world = load_world("train")
    a = train_fnn(world, tmp_path / "a", config=cfg, progress=lambda info: generations.append(info.generation))
    b = train_fnn(world, tmp_path / "b", config=cfg, progress=True)
    assert generations == [0, 1, 2] and a["final_s_metric"] == b["final_s_metric"]
