"""The baseline a user would pick instead: stable-baselines3 PPO on the sim2d gymnasium env, from the lidar
sectors, beside the lidar MO-VBPSO fuzzy controller, at the same number of robot-steps.

1. Trains the fuzzy controller exactly as the default demo preset's lidar baseline (24 particles x 24
   generations, 1000-step episodes from 2 file + 4 random starts, then the verification of candidates),
   counting the robot-steps it simulates (steps of robots still running; an episode ends at a failure).
2. Trains PPO (stable-baselines3 defaults: MlpPolicy 64 x 64, n_steps 2048, batch 64, 10 epochs, lr 3e-4;
   8 copies of the env) for the same number of robot-steps. Its observation is what the fuzzy controller
   reads: S1..S4 clamped to the lidar range (3 m), scaled to [0, 1]; its action the same steering
   command (-1..1 of 3 rad/s); reward the env's (the bounded closeness term, per step survived);
   episodes of 1000 steps from the same 6 training starts.
3. Evaluates both through the same code (``xfuzzy.control.rollout.rollout``): the world file's starts
   plus 4 held-out starts (seed 104729) in train, unseen_hex and unseen_l, 2000 steps: survival, distance
   along the wall, smoothness (share of steps whose command swings across +-0.1 rad/s, mean |change|
   per step) and training time. Prints a Markdown table and the fuzzy controller's rule table (which
   PPO cannot give); writes OUT/results.json.
4. The ratios of PPO to the fuzzy controller, both trained and evaluated in this run: training seconds at
   the same robot-steps, and starts survived over the three worlds.

Needs the ``rl`` extra (``pip install -e '.[rl]'``). One run at the default budget takes minutes of CPU.

    python benchmarks/bench_ppo.py [--seed 0] [--budget N] [--out runs/bench_ppo]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim2d import BatchSim, SimConfig, World, load_world
from sim2d.env import WallFollowEnv
from xfuzzy.bundle import load_bundle
from xfuzzy.control.evaluate import HELD_OUT_SEED_OFFSET, trajectory_metrics
from xfuzzy.control.rollout import LidarInput, RolloutConfig, rollout, start_set
from xfuzzy.control.train import train_fnn
from xfuzzy.fuzzy.labels import rule_table
from xfuzzy.pipeline import PRESETS, UNSEEN

RANGE = 3.0  # m: the lidar range, the top of the fuzzy controller's input universe
MAX_STEER = 3.0  # rad/s: the env's action scale
EVAL_STEPS = 2000
HELD_OUT = 4


class StepCounter:
    """Counts the robot-steps of robots still running in every BatchSim while active (the rollouts' batches
    and the smaller batches they shrink to, :meth:`sim2d.BatchSim.subset`)."""

    def __init__(self) -> None:
        self.count = 0
        self._step = BatchSim.step

    def __enter__(self) -> StepCounter:
        step = self._step

        def counting(sim: BatchSim, steer: np.ndarray) -> Any:
            self.count += int(np.count_nonzero(sim.last.alive))
            return step(sim, steer)

        BatchSim.step = counting  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc: object) -> None:
        BatchSim.step = self._step  # type: ignore[method-assign]


class LidarSectorsEnv(WallFollowEnv):
    """The sim2d env observed as the fuzzy controller sees it: S1..S4 in [0, 3] m scaled to [0, 1]; episodes
    start from the given poses (the fuzzy baseline's training starts); no camera image is rendered."""

    def __init__(self, world: World, config: SimConfig, starts: np.ndarray, max_steps: int) -> None:
        super().__init__(world, config, max_steer=MAX_STEER, max_steps=max_steps)
        self.observation_space = spaces.Box(0.0, 1.0, (4,), dtype=np.float32)  # type: ignore[assignment]
        self._starts = np.asarray(starts, dtype=float)

    def _obs(self) -> np.ndarray:  # type: ignore[override]
        assert self._sim is not None
        return (np.clip(self._sim.last.lidar.left[0], 0.0, RANGE) / RANGE).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        gym.Env.reset(self, seed=seed)
        k = int(self.np_random.integers(len(self._starts)))
        self._sim = BatchSim(self.world, self._starts[k][None], self.config)
        return self._obs(), self._info()


class PolicyController:
    """A trained PPO policy in the shape :func:`xfuzzy.control.rollout.rollout` drives (a one-member swarm)."""

    is_swarm = True
    swarm_size = 1
    input_range = (0.0, RANGE)

    def __init__(self, model: Any) -> None:
        self.model = model

    def clamp_inputs(self, x: np.ndarray) -> np.ndarray:
        return np.clip(x, 0.0, RANGE)

    def output_and_strongest(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        obs = (self.clamp_inputs(x) / RANGE).reshape(-1, 4).astype(np.float32)
        action, _ = self.model.predict(obs, deterministic=True)
        steer = np.clip(np.asarray(action, dtype=float).reshape(x.shape[:2]), -1.0, 1.0) * MAX_STEER
        return steer, np.zeros(x.shape[:2])


def evaluate_both(controllers: dict[str, Any], seed: int) -> list[dict[str, Any]]:
    """Every controller from the same starts of each world, through the same rollout."""
    rows = []
    for wname in ("train", *UNSEEN):
        world = load_world(wname)
        starts = start_set(world, len(world.start_poses), HELD_OUT, seed + HELD_OUT_SEED_OFFSET)
        for label, controller in controllers.items():
            res = rollout(
                controller, world, LidarInput(), RolloutConfig(max_steps=EVAL_STEPS), starts=starts, record=True
            )
            assert res.poses is not None
            steps = res.steps[0]
            along = [
                trajectory_metrics(world, res.poses[:, k], int(steps[k]))["distance_along_wall"]
                for k in range(len(starts))
            ]
            rows.append(
                {
                    "controller": label,
                    "world": wname,
                    "starts": len(starts),
                    "survived": int(np.sum(steps >= EVAL_STEPS)),
                    "collisions": int(res.collision[0].sum()),
                    "lost_wall": int(res.lost_wall[0].sum()),
                    "mean_steps": float(steps.mean()),
                    "along_wall_m": float(np.mean(along)),
                    "swing_rate_mean": float(res.swing_rate[0].mean()),
                    "mean_abs_change_mean": float(res.mean_abs_change[0].mean()),
                }
            )
    return rows


def markdown(rows: list[dict[str, Any]], times: dict[str, float], steps: dict[str, int]) -> str:
    lines = [
        "| controller | world | survived | collisions | lost wall | mean steps | along wall (m) | swings | "
        "mean abs change (rad/s) | robot-steps trained | training (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['controller']} | {r['world']} | {r['survived']}/{r['starts']} | {r['collisions']} | "
            f"{r['lost_wall']} | {r['mean_steps']:.0f} | {r['along_wall_m']:.1f} | {r['swing_rate_mean']:.1%} | "
            f"{r['mean_abs_change_mean']:.3f} | {steps[r['controller']]:,} | {times[r['controller']]:.0f} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget", type=int, default=0, help="PPO robot-steps (default: what MO-VBPSO used)")
    ap.add_argument("--envs", type=int, default=8, help="copies of the env PPO collects from")
    ap.add_argument("--threads", type=int, default=1, help="torch threads for PPO")
    ap.add_argument("--out", default="runs/bench_ppo")
    ap.add_argument("--count-only", action="store_true", help="train the fuzzy controller and count, no PPO")
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(args.threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    world = load_world("train")
    stage = PRESETS["default"].baseline

    with StepCounter() as counter:
        t0 = time.perf_counter()
        train_fnn(world, out / "fnn", config=stage.config(args.seed), seed=args.seed)
        fnn_seconds = time.perf_counter() - t0
    fnn_steps = counter.count
    if args.count_only:
        print(f"MO-VBPSO: {fnn_steps:,} robot-steps simulated, {fnn_seconds:.0f} s")
        return
    upper = stage.particles * (stage.generations + 1) * (stage.starts + stage.random_starts) * stage.steps
    print(
        f"MO-VBPSO: {fnn_steps:,} robot-steps simulated (budget at most {upper:,} + verification), {fnn_seconds:.0f} s"
    )
    fuzzy = load_bundle(out / "fnn" / "bundle", kind="tsk")

    budget = args.budget or fnn_steps
    sim = SimConfig()
    starts = start_set(world, stage.starts, stage.random_starts, args.seed, sim)
    env = make_vec_env(lambda: LidarSectorsEnv(world, sim, starts, stage.steps), n_envs=args.envs, seed=args.seed)
    model = PPO("MlpPolicy", env, seed=args.seed, device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=budget)
    ppo_seconds = time.perf_counter() - t0
    ppo_steps = int(model.num_timesteps)
    print(f"PPO: {ppo_steps:,} robot-steps, {ppo_seconds:.0f} s")

    labels = {"fuzzy (MO-VBPSO, lidar)": fuzzy, "PPO (lidar S1..S4)": PolicyController(model)}
    rows = evaluate_both(labels, args.seed)
    times = {"fuzzy (MO-VBPSO, lidar)": fnn_seconds, "PPO (lidar S1..S4)": ppo_seconds}
    steps = {"fuzzy (MO-VBPSO, lidar)": fnn_steps, "PPO (lidar S1..S4)": ppo_steps}
    table = markdown(rows, times, steps)
    print(table)
    fuzzy_label, ppo_label = labels
    survived = {k: sum(r["survived"] for r in rows if r["controller"] == k) for k in labels}
    starts = sum(r["starts"] for r in rows if r["controller"] == fuzzy_label)
    print(
        f"ratio PPO / MO-VBPSO, same run: training time {ppo_seconds / fnn_seconds:.2f}x at "
        f"{ppo_steps / fnn_steps:.2f}x the robot-steps; starts survived {survived[ppo_label]}/{starts} "
        f"against {survived[fuzzy_label]}/{starts}\n"
    )
    print("The fuzzy controller's rules (PPO's policy is a 4-64-64-1 network with no such table):\n")
    print(rule_table(fuzzy).to_markdown())
    result = {"seed": args.seed, "rows": rows, "train_seconds": times, "robot_steps": steps, "table": table}
    (out / "results.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out / 'results.json'}")


if __name__ == "__main__":
    main()
