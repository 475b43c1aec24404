"""The gymnasium environment: one robot following the wall on its left."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim2d.batch import BatchSim
from sim2d.config import EPISODE_STEPS, SimConfig
from sim2d.topview import TopView
from sim2d.world import World, load_world


class WallFollowEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """Follow the wall on the left of a Pioneer-2-like robot, from a camera or a lidar.

    ## Observation
    A dict:

    | key      | space                          | meaning                                         |
    |----------|--------------------------------|-------------------------------------------------|
    | camera   | Box(0, 255, (H, W, 3), uint8)  | the camera image (64 x 64 by default)           |
    | lidar    | Box(0, sentinel, (8,), float32) | sector distances S1..S8 in m (out of range: 10) |
    | in_range | MultiBinary(8)                 | whether each sector sees a wall within range    |

    ## Action
    Box(-1, 1, (1,), float32): the steering command as a fraction of ``max_steer`` (3 rad/s by
    default); the robot turns at yaw rate ``action * max_steer`` rad/s, positive to the left. The
    wheels saturate at 5.24 rad/s, so beyond about +-1.6 rad/s only the inner wheel slows.

    ## Reward
    Per step survived: ``1 - min(1, |SN2 - target| / target)``, the closeness term of the paper's
    f3 in a bounded form (SN2 is the auxiliary sensor's 75-degree beam); 0 on the failing step.

    ## Episode end
    Terminated on failure (collision or lost the wall, thresholds in ``SimConfig.failure``);
    truncated after ``max_steps`` steps (default ``sim2d.config.EPISODE_STEPS``, 2000).

    ## Arguments
    ``world``: a World or a shipped world's name / a path (default ``"train"``); ``config``: a
    ``SimConfig``; ``render_mode``: ``None`` or ``"rgb_array"`` (a top view); ``target``: the wall
    distance of the reward, m (default 0.8); ``max_steps``: the episode length.
    ``reset(options={"pose": (x, y, heading_rad)})`` starts at a given pose; otherwise a start pose
    of the world is drawn with the seeded generator.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012  (gymnasium API)

    def __init__(
        self,
        world: World | str = "train",
        config: SimConfig | None = None,
        render_mode: str | None = None,
        target: float = 0.8,
        max_steer: float = 3.0,
        max_steps: int = EPISODE_STEPS,
    ) -> None:
        if max_steps < 1:
            raise ValueError(f"max_steps: expected a positive number of steps, got {max_steps}")
        self.max_steps = max_steps
        self.world = load_world(world) if isinstance(world, str) else world
        self.config = config or SimConfig()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.target = target
        cam, lid = self.config.camera, self.config.lidar
        self.observation_space = spaces.Dict(  # type: ignore[assignment]
            {
                "camera": spaces.Box(0, 255, (cam.height, cam.width, 3), dtype=np.uint8),
                "lidar": spaces.Box(0.0, lid.sentinel, (lid.n_sectors,), dtype=np.float32),
                "in_range": spaces.MultiBinary(lid.n_sectors),
            }
        )
        self.max_steer = max_steer
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self._sim: BatchSim | None = None
        self._top: TopView | None = None

    def _obs(self) -> dict[str, np.ndarray]:
        assert self._sim is not None
        last = self._sim.last
        return {
            "camera": self._sim.render()[0],
            "lidar": last.lidar.sectors[0].astype(np.float32),
            "in_range": last.lidar.in_range[0].astype(np.int8),
        }

    def _info(self) -> dict[str, Any]:
        assert self._sim is not None
        last = self._sim.last
        return {
            "pose": last.poses[0].copy(),
            "aux": last.aux[0].copy(),
            "collision": bool(last.failure.collision[0]),
            "lost_wall": bool(last.failure.lost_wall[0]),
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if options and "pose" in options:
            pose = np.asarray(options["pose"], dtype=float).reshape(3)
        else:
            k = int(self.np_random.integers(len(self.world.start_poses)))
            s = self.world.start_poses[k]
            pose = np.array([s.x, s.y, s.theta])
        self._sim = BatchSim(self.world, pose[None], self.config)
        return self._obs(), self._info()

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._sim is None:
            raise RuntimeError("call reset() before step()")
        steer = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], -1.0, 1.0)) * self.max_steer
        last = self._sim.step(np.array([steer]))
        terminated = not bool(last.alive[0])
        sn2 = float(last.aux[0, 1])
        reward = 0.0 if terminated else 1.0 - min(1.0, abs(sn2 - self.target) / self.target)
        truncated = (not terminated) and int(last.steps[0]) >= self.max_steps
        return self._obs(), reward, terminated, truncated, self._info()

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._top is None:
            self._top = TopView(self.world)
        poses = self._sim.poses if self._sim is not None else np.zeros((0, 3))
        return self._top.draw(poses, self.config.robot.radius)
