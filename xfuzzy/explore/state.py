"""What the explorer computes for a pose: everything the page shows, as JSON-ready data.

:class:`Explorer` holds the one controller and the one world the app was started with (nothing a
request says can change them): the controller as :func:`xfuzzy.explain.load.load_controller` loads it
for every command. For a pose it gives what the robot senses there and why it steers as
it does (:meth:`Explorer.state`), the chain occlusion map of the steering for a hybrid
(:meth:`Explorer.occlusion`), and the trajectory the controller drives from there
(:meth:`Explorer.play`). Every number comes from the library's own functions, the ones the rollouts,
``xfuzzy evaluate`` and the report use:

- the lidar: :class:`sim2d.sensors.Sensors` (what :class:`sim2d.BatchSim` reads every step);
- the camera frame: :class:`sim2d.Camera`; the CNN's eq. 9 distances: the input source's estimator
  (:func:`xfuzzy.vision.inference.estimator_for`: the bundle's own arithmetic, as every command drives
  it), its regression
  head and in-range probability: :func:`xfuzzy.explain.chain.chain_trace`;
- the rules: :func:`xfuzzy.explain.rules.firing_trace` (memberships, raw and normalised firing) and
  :func:`xfuzzy.explain.chain.decision_sensitivity` (d steer / d S, the smallest one-input change
  that flips the turn, searched over the controller's input universe), at the inputs as the rules
  read them (clamped into that universe), as :func:`xfuzzy.explain.timeline.rule_timeline` runs them
  for the report's timeline;
- the occlusion map: :func:`xfuzzy.explain.chain_incremental.chain_occlusion_maps`;
- the trajectory: :func:`xfuzzy.control.evaluate.evaluate` from a world whose only start pose is the
  requested one, with the configuration ``xfuzzy evaluate`` uses.
"""

from __future__ import annotations

import base64
import dataclasses
import math
import threading
import time
from typing import Any

import numpy as np

from sim2d import Camera, SimConfig, World
from sim2d.sensors import Sensors, check_failure
from sim2d.world import Pose
from xfuzzy.explain.jsonable import jsonable
from xfuzzy.explain.load import LoadedController
from xfuzzy.fuzzy.tsk import input_universe

#: Longest trajectory one play request may ask for, control steps.
MAX_PLAY_STEPS = 2000
#: Occlusion strides the page may ask for, pixels (patch side = stride): coarse first, then fine.
OCCLUSION_STRIDES = (8, 4)
#: Grid step of the flip search, m (the report's timeline uses 0.02), and its bisection tolerance, m (the page
#: shows millimetres).
FLIP_RESOLUTION = 0.01
FLIP_TOLERANCE = 1e-6
#: Points of each membership curve sent to the page.
CURVE_POINTS = 121


class Explorer:
    """One controller in one world: the data behind every panel of the page, for any valid pose."""

    def __init__(self, loaded: LoadedController, world: World, sim: SimConfig | None = None) -> None:
        self.loaded = loaded
        self.world = world
        self.sim = sim or loaded.sim
        self.sensors = Sensors(world.segments, self.sim.lidar, self.sim.aux)
        self.camera = Camera(world, self.sim.camera) if loaded.hybrid is not None else None
        self._play = threading.Lock()  # one rollout at a time: the two cores serve the drags meanwhile
        self._sky: np.ndarray | None = None
        if self.camera is not None:
            from xfuzzy.explain.maps import sky_rows_from_camera

            self._sky = sky_rows_from_camera(self.camera)
        self._info = self._make_info()

    def warm(self) -> None:
        """Compute once at a start pose (the compiled ray caster and the first torch passes take a second)."""
        start = self.world.start_poses[0] if self.world.start_poses else None
        pose = np.array([start.x, start.y, start.theta]) if start else None
        if pose is None:
            x0, y0, x1, y1 = self.world.bounds
            pose = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
        self.state(pose)
        if self.is_hybrid:
            for stride in OCCLUSION_STRIDES:
                self.occlusion(pose, stride)

    @property
    def is_hybrid(self) -> bool:
        return self.loaded.hybrid is not None

    def info(self) -> dict[str, Any]:
        """The fixed part of the page: world, robot, sensors, the rules and their membership curves."""
        return self._info

    def _make_info(self) -> dict[str, Any]:
        from xfuzzy.explain.rules import membership_curves
        from xfuzzy.fuzzy.labels import LABEL_NAMES, default_scale, rule_table

        tsk, w, lidar = self.loaded.controller, self.world, self.sim.lidar
        lo, hi = input_universe(tsk)
        scale = default_scale(tsk)
        table = rule_table(tsk, scale)
        curves = membership_curves(tsk, x=np.linspace(lo, hi, CURVE_POINTS), scale=scale)
        angles = lidar.beam_angles
        edges = lidar.sector_edges
        camera = None if self.camera is None else {"width": self.sim.camera.width, "height": self.sim.camera.height}
        return jsonable(
            {
                "label": self.loaded.label,
                "kind": self.loaded.kind,
                "world": {
                    "name": w.name,
                    "bounds": list(w.bounds),
                    "obstacles": [{"name": o.name, "polygon": o.polygon} for o in w.obstacles],
                    "start_poses": [[p.x, p.y, p.theta] for p in w.start_poses],
                },
                "robot": {"radius": self.sim.robot.radius},
                "lidar": {
                    "max_range": lidar.max_range,
                    "sentinel": lidar.sentinel,
                    # S1..S4: (left edge, right edge) relative to the heading, rad
                    "sectors": [[angles[edges[k]], angles[edges[k + 1] - 1]] for k in range(tsk.n_inputs)],
                },
                "camera": camera,
                "controller": {
                    "input_names": list(tsk.input_names),
                    "output_name": tsk.output_name,
                    "universe": [lo, hi],
                    "clamped": tsk.input_range is not None,
                    "rules": table.rules_text(),
                    "labels": [[a.label for a in row.antecedents] for row in table.rows],
                    "terms": curves.text,
                    "label_names": dict(LABEL_NAMES),
                    "consequents": tsk.centre_commands(),
                    "curves": {"x": curves.x, "mu": curves.mu},
                },
                "limits": {"max_play_steps": MAX_PLAY_STEPS, "strides": list(OCCLUSION_STRIDES)},
            }
        )

    # -- one pose ---------------------------------------------------------------------------------

    def frame(self, pose: np.ndarray) -> np.ndarray:
        """The camera frame (1, H, W, 3) uint8 at a pose (a hybrid only)."""
        assert self.camera is not None
        return self.camera.render(np.asarray(pose, dtype=float).reshape(1, 3))

    def state(self, pose: np.ndarray) -> dict[str, Any]:
        """Everything the page shows at a pose (a valid one: :func:`xfuzzy.explore.params.pose`)."""
        from xfuzzy.explain.chain import decision_sensitivity
        from xfuzzy.explain.rules import firing_trace
        from xfuzzy.explain.why import decision

        t0 = time.perf_counter()
        tsk = self.loaded.controller
        p = np.asarray(pose, dtype=float).reshape(1, 3)
        reading = self.sensors.lidar(p)
        truth = reading.sectors[:, : tsk.n_inputs]
        failure = check_failure(reading.sectors, np.zeros(1, dtype=bool), self.sim.failure)
        out: dict[str, Any] = {"cnn": None, "frame": None}
        if self.is_hybrid:
            inputs, out["cnn"], out["frame"] = self._camera_part(p)
        else:
            inputs = truth  # LidarInput: S1..S4 as the lidar reads them
        read_as = tsk.clamp_inputs(inputs)  # as the rules read them (the report's timeline explains these too)
        fuzzy = firing_trace(tsk, read_as)
        sens = decision_sensitivity(
            tsk, read_as, search_range=input_universe(tsk), resolution=FLIP_RESOLUTION, tol=FLIP_TOLERANCE
        )
        out.update(
            {
                "pose": p[0],
                "clearance": float(self.world.clearance(p[:, :2])[0]),
                "would_fail": {"collision": bool(failure.collision[0]), "lost_wall": bool(failure.lost_wall[0])},
                "lidar": truth[0],
                "lidar_in_range": reading.in_range[0, : tsk.n_inputs],
                "inputs": inputs[0],
                "read_as": read_as[0],
                "membership": fuzzy.membership_degrees[0],
                "raw": fuzzy.firing_strengths[0],
                "log10_raw": fuzzy.log_firing_strengths[0] / math.log(10.0),
                "normalised": fuzzy.normalised_firing_strengths[0],
                "dominant": int(fuzzy.dominant_rule[0]),
                "steer": float(fuzzy.outputs[0]),
                "gradient": sens.gradient[0],
                "flip_delta": sens.flip_delta[0],
                "flip_value": sens.flip_value[0],
                "search_range": list(sens.search_range),
                "why": decision(tsk, inputs[0]).to_dict(),
                "surface": _surface_here(tsk, read_as[0], sens.gradient[0]),
            }
        )
        data = jsonable(out)
        data["ms"] = round(1000 * (time.perf_counter() - t0), 2)
        return data

    def _camera_part(self, p: np.ndarray) -> tuple[np.ndarray, dict[str, Any], dict[str, Any]]:
        """(eq. 9 inputs (1, 4), the CNN panel, the frame) at a pose, for a hybrid."""
        from xfuzzy.explain.chain import chain_trace
        from xfuzzy.explain.uncertainty import members_readings, steering_band

        hybrid = self.loaded.hybrid
        assert hybrid is not None
        frame = self.frame(p)
        inputs = np.asarray(self.loaded.estimator(frame), dtype=np.float64)  # what the rollout's source gives
        trace = chain_trace(hybrid.cnn, self.loaded.controller, frame)
        band = steering_band(self.loaded.controller, members_readings(self.loaded.estimator, frame))
        cnn = {
            "distances": inputs[0],
            "regression": trace.regression[0],
            "probability": trace.in_range_probability[0],
            "in_range": inputs[0] != hybrid.cnn.cfg.sentinel,
            # the perturbation ensemble's steering band here (xfuzzy.explain.uncertainty)
            "band": [float(band["low"][0]), float(band["high"][0])],
            "unsure": bool(band["unsure"][0]),
        }
        h, w = frame.shape[1:3]
        picture = {"width": w, "height": h, "rgb": base64.b64encode(frame[0].tobytes()).decode("ascii")}
        return inputs, cnn, picture

    def occlusion(self, pose: np.ndarray, stride: int) -> dict[str, Any]:
        """The chain occlusion map of the steering at a pose (patch side = ``stride``), NaN rows -> None."""
        from xfuzzy.explain.chain_incremental import chain_occlusion_maps

        if self.loaded.hybrid is None:
            raise ValueError("a lidar controller has no camera, so no occlusion map")
        t0 = time.perf_counter()
        maps = chain_occlusion_maps(
            self.loaded.hybrid.cnn,
            self.loaded.controller,
            self.frame(pose),
            stride=stride,
            window=stride,
            sky_rows=self._sky,
        )
        data = jsonable({"pose": np.asarray(pose, dtype=float), "stride": stride, "map": maps[0]})
        data["ms"] = round(1000 * (time.perf_counter() - t0), 2)
        return data

    # -- a trajectory -----------------------------------------------------------------------------

    def source(self) -> Any:
        """A fresh input source, as ``xfuzzy evaluate`` builds it (its frame buffer is not shared)."""
        return self.loaded.fresh_source()

    def play(self, pose: np.ndarray, steps: int) -> dict[str, Any]:
        """The controller driven from a pose for up to ``steps`` steps: :func:`xfuzzy.control.evaluate.evaluate`
        from a world whose only start pose is this one (the configuration of ``xfuzzy evaluate``)."""
        from xfuzzy.control.evaluate import EvalConfig, evaluate
        from xfuzzy.control.rollout import RolloutConfig

        x, y, theta = (float(v) for v in np.asarray(pose, dtype=float))
        world = dataclasses.replace(self.world, start_poses=(Pose(x, y, theta),))
        config = EvalConfig(max_steps=steps, n_starts=1, rollout=RolloutConfig(sim=self.sim))
        t0 = time.perf_counter()
        with self._play:
            summary, res = evaluate(self.loaded.controller, world, self.source(), config)
        assert res.poses is not None and res.steer is not None and res.inputs is not None
        n = int(res.steps[0, 0])
        run = summary["runs"][0]
        data = jsonable(
            {
                "start": [x, y, theta],
                "steps": n,
                "max_steps": steps,
                "survived": run["survived"],
                "collision": run["collision"],
                "lost_wall": run["lost_wall"],
                "laps": run["laps"],
                "wall_distance_mean": run["wall_distance_mean"],
                "poses": res.poses[: n + 1, 0],
                "steer": res.steer[:n, 0],
                "inputs": res.inputs[:n, 0],
            }
        )
        data["ms"] = round(1000 * (time.perf_counter() - t0), 2)
        return data


#: Grid points per axis of the explorer's surface.
SURFACE_GRID = 21


def _surface_here(tsk: Any, read_as: np.ndarray, gradient: np.ndarray) -> dict[str, Any]:
    """The steering over the two inputs it is most sensitive to here (largest |d steer / d S|), the other
    inputs held at their values here, and where this state lies on it."""
    from xfuzzy.explain.surface import control_surface

    a, b = sorted(np.argsort(-np.abs(gradient), kind="stable")[:2].tolist())
    names = tsk.input_names
    held = {names[j]: float(read_as[j]) for j in range(tsk.n_inputs) if j not in (a, b)}
    s = control_surface(tsk, names[a], names[b], held, n=SURFACE_GRID)
    return {
        "x_name": s.x_name,
        "y_name": s.y_name,
        "x": s.x.tolist(),
        "y": s.y.tolist(),
        "steer": s.steer.tolist(),
        "fixed": s.fixed,
        "point": [float(read_as[a]), float(read_as[b])],
    }
