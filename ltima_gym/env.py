"""The LTI-maneuver automaton as a Gymnasium environment."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ltima_gym.scenarios import (
    PAPER_SCENARIOS,
    Scenario,
    load_scenario,
    paper_scenario,
    random_street,
)
from ltima_gym.trajectory import StepRecord, Trajectory
from ltima_gym.vehicle import XCELL, Vehicle
from ltima_gym.world import inverse_directions, ranges_from_cast, ray_ranges, segment_meets

__all__ = ["LTIMAEnv", "RewardWeights"]

_OBS_BOUND = 1.0e4
_INV_TINY = float(inverse_directions(np.zeros(1))[0])  # what a zero component inverts to


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the named reward components (reported unweighted in ``info["rewards"]``)."""

    time: float = 1.0
    """Per second elapsed; the component is ``-duration`` [1/s]."""
    goal: float = 100.0
    """Bonus on arrival; the component is 1 on the arriving step."""
    collision: float = 100.0
    """Penalty on collision; the component is 1 on the colliding step."""
    progress: float = 0.0
    """Potential-based shaping ``Phi(s') - Phi(s)`` with ``Phi = -|goal - p| / v_max`` [1/s]."""

    def __post_init__(self) -> None:
        for f in ("time", "goal", "collision", "progress"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"RewardWeights.{f} must be a finite number >= 0, got {v!r}")


class LTIMAEnv(gym.Env):
    """Fly the X-Cell LTI-maneuver automaton down a street to a goal, as fast as possible.

    ## Description
    The vehicle of Schouwenaars et al. (AIAA GNC 2005): velocity-controlled LTI modes (hover,
    cruise) scheduled by planar speed, and pre-programmed maneuvers (split-S, hammerhead) that
    jump the state by a fixed affine map over a fixed duration. The world is a straight street
    with box obstacles, each enlarged by a safety margin. The model lives in
    :class:`ltima_gym.vehicle.Vehicle` and :class:`ltima_gym.world.World`; this class adds no
    physics of its own.

    ## Action Space
    ``Dict({"maneuver": Discrete(P + 1), "velocity": Box(-v_max, v_max, (D,))})``, D = 2 when
    planar (default), 3 otherwise. ``maneuver = 0`` flies one LTI step of ``dt`` with the velocity
    command [m/s]; ``maneuver = k`` starts maneuver ``k - 1`` of the library (split-S,
    hammerhead), lasting its ``duration``. A maneuver whose entry conditions (eq. 34-35) fail is
    not executed: the step flies the velocity command instead and ``info["maneuver_rejected"]``
    says why. The command saturates as a velocity controller would (see
    :class:`~ltima_gym.vehicle.Vehicle`): radially to ``v_max``, then the velocity change is
    scaled down until the acceleration fits the mode's two-circle profile; ``info["command"]`` is
    the command applied. NaN, wrong shapes or values outside the box raise ``ValueError``.

    ## Observation Space
    ``Box(float32)``, D as above, L modes, P maneuvers, K rays:

    | index                      | meaning                                           | unit |
    |----------------------------|---------------------------------------------------|------|
    | 0 .. D-1                   | velocity                                          | m/s  |
    | D                          | planar speed                                      | m/s  |
    | D+1 .. 2D                  | goal minus position                               | m    |
    | 2D+1                       | distance to goal                                  | m    |
    | 2D+2 .. 3D+1               | velocity one step earlier (for eq. 35)            | m/s  |
    | 3D+2 .. 3D+L+1             | one-hot of the scheduled mode                     | -    |
    | 3D+L+2 .. 3D+L+P+1         | 1 where a maneuver's entry conditions hold now    | -    |
    | 3D+L+P+2 ..                | ranges along K fixed inertial directions to the   | m    |
    |                            | enlarged obstacles and walls, capped at ray_range |      |

    Rays point at angles ``2 pi k / K`` counter-clockwise from +x. All bounds are finite
    (+-1e4). The full state and world for planners: ``state``, ``previous_velocity``, ``world``,
    ``vehicle``, ``scenario``, and ``trajectory`` (the record of the episode so far).

    ## Rewards
    ``-time * duration + goal * [arrived] - collision * [collided] + progress * dPhi``, each
    component named in ``info["rewards"]`` and weighted by :class:`RewardWeights`.
    ``info["cost"]`` is 1 when the step entered an enlarged obstacle (the safety-margin
    constraint) and 0 otherwise, for constrained RL.

    ## Starting State
    The scenario's start state: a preset (``"paper1"`` ... ``"paper6"``), a :class:`Scenario`, a
    scenario file path, or ``"random"`` for a street drawn from the seeded generator at every
    reset. ``reset(options={"scenario": ...})`` switches scenario for one episode.

    ## Episode End
    Terminated on arrival (the path passes within ``goal_radius`` of the goal) or collision (the
    path enters an enlarged obstacle or wall when ``collision_on="margin"``, the default; the
    obstacle itself when ``"contact"``). Truncated once ``max_time`` seconds have elapsed.

    ## Arguments
    ``scenario``, ``vehicle`` (default :data:`XCELL`), ``max_time`` [s], ``n_rays``,
    ``ray_range`` [m], ``reward`` (:class:`RewardWeights`), ``collision_on``, ``random_options``
    (keyword arguments of :func:`random_street`), ``render_mode`` ("human", "rgb_array").

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scenario: str | Path | Scenario = "paper1",
        vehicle: Vehicle = XCELL,
        max_time: float = 60.0,
        n_rays: int = 16,
        ray_range: float = 60.0,
        reward: RewardWeights | None = None,
        collision_on: str = "margin",
        random_options: dict[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if not isinstance(vehicle, Vehicle):
            raise ValueError(f"vehicle must be a Vehicle, got {type(vehicle).__name__}")
        if not (math.isfinite(max_time) and max_time > 0):
            raise ValueError(f"max_time must be > 0 s, got {max_time}")
        if not (isinstance(n_rays, int) and n_rays >= 0):
            raise ValueError(f"n_rays must be an integer >= 0, got {n_rays!r}")
        if not (math.isfinite(ray_range) and ray_range > 0):
            raise ValueError(f"ray_range must be > 0 m, got {ray_range}")
        if collision_on not in ("margin", "contact"):
            raise ValueError(f'collision_on must be "margin" or "contact", got {collision_on!r}')
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        self.vehicle = vehicle
        self.max_time = float(max_time)
        self.ray_range = float(ray_range)
        self.reward_weights = reward if reward is not None else RewardWeights()
        self.collision_on = collision_on
        self.render_mode = render_mode
        self._random_options = dict(random_options or {})
        self._scenario_source = self._scenario_factory(scenario)
        self._dim = 2 if vehicle.planar else 3
        self._planar = vehicle.planar
        angles = 2.0 * np.pi * np.arange(n_rays) / max(n_rays, 1)
        self._ray_dirs = np.stack([np.cos(angles), np.sin(angles), np.zeros(n_rays)], axis=1)
        self._ray_dirs[np.abs(self._ray_dirs) < 1e-15] = 0.0
        d, n_modes, n_man = self._dim, vehicle.n_modes, vehicle.n_maneuvers
        self.action_space = spaces.Dict({
            "maneuver": spaces.Discrete(n_man + 1),
            "velocity": spaces.Box(-vehicle.v_max, vehicle.v_max, (d,), np.float32),
        })
        self._obs_size = 3 * d + 2 + n_modes + n_man + n_rays
        sizes = {"velocity": d, "speed": 1, "goal": d, "goal_distance": 1,
                 "previous_velocity": d, "mode": n_modes, "maneuvers": n_man, "ranges": n_rays}
        offsets = np.cumsum([0] + list(sizes.values()))
        self.observation_slices: dict[str, slice] = {name: slice(int(a), int(b))
                        for name, a, b in zip(sizes, offsets[:-1], offsets[1:])}
        """Where each observation entry lies (see the table in the class docstring)."""
        self._obs = np.zeros(self._obs_size, dtype=np.float32)
        self._n_rays = n_rays
        self._ray_inv = inverse_directions(self._ray_dirs)
        self._cast_origins = np.zeros((n_rays + 1, 3))
        self._cast_inv = np.vstack([self._ray_inv, np.ones((1, 3))])
        self._mode = 0
        self.observation_space = spaces.Box(-_OBS_BOUND, _OBS_BOUND, (self._obs_size,), np.float32)
        self.maneuver_names: tuple[str, ...] = ("none",) + tuple(m.name for m in vehicle.maneuvers)
        self.scenario: Scenario | None = None
        self.state = np.zeros(6)
        self.previous_velocity = np.zeros(3)
        self.t = 0.0
        self.trajectory: Trajectory | None = None
        self._renderer: Any = None

    # -- scenarios ----------------------------------------------------------------------------
    def _scenario_factory(self, scenario: Any) -> Callable[[np.random.Generator], Scenario]:
        if isinstance(scenario, Scenario):
            return lambda rng: scenario
        if isinstance(scenario, str) and scenario == "random":
            options = self._random_options
            return lambda rng: random_street(rng, **options)
        if isinstance(scenario, str) and scenario in PAPER_SCENARIOS:
            fixed = paper_scenario(scenario)
            return lambda rng: fixed
        if isinstance(scenario, (str, Path)):
            fixed = load_scenario(scenario)
            return lambda rng: fixed
        raise ValueError(f"scenario must be a preset name (paper1..paper6), 'random', a "
                         f"Scenario or a path to a scenario file, got {scenario!r}")

    @property
    def world(self):
        if self.scenario is None:
            raise RuntimeError("call reset() before reading the world")
        return self.scenario.world

    # -- Gymnasium API ------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        source = self._scenario_source
        if options and "scenario" in options:
            source = self._scenario_factory(options["scenario"])
        scenario = source(self.np_random)
        state = np.array(scenario.start_state, dtype=float)
        if self.vehicle.planar:
            if state[2] != 0.0 or state[5] != 0.0:
                raise ValueError(f"scenario {scenario.name!r}: a planar vehicle needs z = vz = 0 "
                                 f"at the start, got z={state[2]}, vz={state[5]}")
        self.scenario = scenario
        self._geometry = scenario.world.geometry
        self._contact = scenario.world.contact_geometry
        self._goal = np.asarray(scenario.world.goal)
        self._goal_radius2 = scenario.world.goal_radius ** 2
        self.state = state
        self.previous_velocity = state[3:6].copy()
        self._mode = self.vehicle.mode_of(state)
        self.t = 0.0
        self.trajectory = Trajectory(scenario.name, scenario.world)
        self.trajectory.final_state = state
        self._mask = self.vehicle.available_list(self.state, self.previous_velocity)
        self._potential = -self._goal_distance(state) / self.vehicle.v_max
        if self.render_mode == "human":
            self.render()
        ranges = ray_ranges(self._geometry, state[:3], self._ray_inv, self.ray_range,
                            self._planar)
        return self._observation(ranges), {"t": 0.0, "mode": self.vehicle.modes[self._mode].name,
                                           "clearance": self._clearance()}

    def step(self, action: dict[str, Any]) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.scenario is None:
            raise RuntimeError("call reset() before step()")
        maneuver, command = self._parse_action(action)
        vehicle, state, geometry = self.vehicle, self.state, self._geometry
        rejected = executed = None
        if maneuver > 0:
            rejected = vehicle.entry_violation(state, self.previous_velocity, maneuver - 1)
            if rejected is None:
                executed = maneuver - 1
        k = self._n_rays
        if executed is None:
            result = vehicle.lti_step(state, command)
            nxt, applied, scale, flown_mode = result.state, result.command, result.scale, result.mode
            path = None
            duration = vehicle.dt
            # One slab test for the step's segment (row k) and the rays from the new position.
            origins, inv = self._cast_origins, self._cast_inv
            a0, a1, a2 = state[:3].tolist()
            b0, b1, b2 = nxt[:3].tolist()
            origins[:k] = (b0, b1, b2)
            origins[k] = (a0, a1, a2)
            n0, n1, n2 = b0 - a0, b1 - a1, b2 - a2
            inv[k] = (1.0 / n0 if n0 else _INV_TINY, 1.0 / n1 if n1 else _INV_TINY,
                      1.0 / n2 if n2 else _INV_TINY)
            y_lo, y_hi = geometry.band_in
            margin_hit = not (y_lo <= b1 <= y_hi)
            if geometry.n:
                enter, leave = geometry.cast(origins, inv, self._planar)
                margin_hit = margin_hit or bool(segment_meets(enter[k], leave[k]).any())
                ranges = ranges_from_cast(geometry, nxt, inv[:k], enter[:k], leave[:k],
                                          self.ray_range)
            else:
                ranges = ranges_from_cast(geometry, nxt, inv[:k], None, None, self.ray_range)
            seg_from, seg_to = state[None, :3], nxt[None, :3]
        else:
            flown_mode = self._mode
            nxt = vehicle.maneuver_step(state, executed)
            path = vehicle.maneuver_path(state, executed)
            duration = vehicle.maneuvers[executed].duration
            applied, scale = None, 1.0
            seg_from, seg_to = path[:-1], path[1:]
            margin_hit = bool(geometry.segments_collide(seg_from, seg_to).any())
            ranges = ray_ranges(geometry, nxt[:3], self._ray_inv, self.ray_range, self._planar)
        if self.collision_on == "margin":
            collided = margin_hit
        else:
            collided = bool(self._contact.segments_collide(seg_from, seg_to).any())
        if collided:
            arrived = False
        elif path is None:
            arrived = self._segment_reaches_goal(state, nxt)
        else:
            arrived = self._path_reaches_goal(seg_from, seg_to)

        potential_before = self._potential
        self._potential = -self._goal_distance(nxt) / vehicle.v_max
        self.previous_velocity = state[3:6]
        self.state = nxt
        self._mode = vehicle.mode_of(nxt)
        t0 = self.t
        self.t += duration
        components = {
            "time": -duration,
            "goal": float(arrived),
            "collision": float(collided),
            "progress": self._potential - potential_before,
        }
        w = self.reward_weights
        reward = (w.time * components["time"] + w.goal * components["goal"]
                  - w.collision * components["collision"] + w.progress * components["progress"])
        terminated = arrived or collided
        truncated = (not terminated) and self.t >= self.max_time - 1e-9
        self._mask = vehicle.available_list(nxt, state[3:6])

        traj = self.trajectory
        mode_name = vehicle.modes[flown_mode].name
        maneuver_name = None if executed is None else vehicle.maneuvers[executed].name
        traj.steps.append(StepRecord(t0, state, mode_name, maneuver_name, applied, duration,
                                     nxt, path))
        traj.final_state = nxt
        traj.collided = collided
        if arrived:
            traj.arrived, traj.arrival_time = True, self.t
        info = {
            "t": self.t,
            "duration": duration,
            "mode": mode_name,
            "maneuver": maneuver_name,
            "maneuver_rejected": rejected,
            "command": applied,
            "saturation": 1.0 - scale,
            "rewards": components,
            "cost": float(margin_hit),
            "clearance": self._clearance(),
            "arrived": arrived,
            "collided": collided,
        }
        if self.render_mode == "human":
            self.render()
        return self._observation(ranges), float(reward), terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        """Which entries of ``Discrete(P + 1)`` can be executed now (0, no maneuver, always)."""
        return np.array([True] + self._mask)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode to the env")
            return None
        from ltima_gym import rendering

        if self._renderer is None:
            self._renderer = rendering.Renderer(self.render_mode)
        return self._renderer.draw(self.trajectory, self.vehicle)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- helpers ------------------------------------------------------------------------------
    def _parse_action(self, action: Any) -> tuple[int, tuple[float, float, float]]:
        try:
            maneuver, velocity = action["maneuver"], action["velocity"]
            if len(action) != 2:
                raise KeyError
        except (KeyError, TypeError, IndexError):
            raise ValueError('action must be a dict {"maneuver": int in [0, P], "velocity": '
                             f'array of shape ({self._dim},)}}, got {action!r}') from None
        n = self.vehicle.n_maneuvers
        if isinstance(maneuver, np.ndarray) and maneuver.shape == ():
            maneuver = maneuver.item()
        if (isinstance(maneuver, bool) or not isinstance(maneuver, (int, np.integer))
                or not 0 <= maneuver <= n):
            names = ", ".join(f"{i + 1} = {m.name}" for i, m in enumerate(self.vehicle.maneuvers))
            raise ValueError(f"action['maneuver'] must be an integer in [0, {n}] (0 = none, "
                             f"{names}), got {maneuver!r}")
        try:
            comps = velocity.tolist() if isinstance(velocity, np.ndarray) else list(velocity)
            if len(comps) != self._dim:
                raise TypeError
            vx, vy = float(comps[0]), float(comps[1])
            vz = float(comps[2]) if self._dim == 3 else 0.0
        except (TypeError, ValueError):
            raise ValueError(f"action['velocity'] must be {self._dim} numbers, got shape "
                             f"{np.shape(velocity)}") from None
        bound = self.vehicle.v_max * (1 + 1e-6)
        if not (abs(vx) <= bound and abs(vy) <= bound and abs(vz) <= bound):  # False for NaN
            raise ValueError(f"action['velocity'] must be finite and within "
                             f"[-{self.vehicle.v_max}, {self.vehicle.v_max}] m/s, got "
                             f"{np.asarray(velocity).tolist()}")
        return int(maneuver), (vx, vy, vz)

    def _goal_distance(self, state: np.ndarray) -> float:
        (x, y, z), (gx, gy, gz) = state[:3].tolist(), self.scenario.world.goal
        return math.sqrt((x - gx) ** 2 + (y - gy) ** 2 + (z - gz) ** 2)

    def _segment_reaches_goal(self, a: np.ndarray, b: np.ndarray) -> bool:
        (ax, ay, az), (bx, by, bz) = a[:3].tolist(), b[:3].tolist()
        gx, gy, gz = self.scenario.world.goal
        dx, dy, dz = bx - ax, by - ay, bz - az
        rx, ry, rz = gx - ax, gy - ay, gz - az
        dd = dx * dx + dy * dy + dz * dz
        s = 0.0 if dd == 0.0 else min(max((rx * dx + ry * dy + rz * dz) / dd, 0.0), 1.0)
        cx, cy, cz = rx - s * dx, ry - s * dy, rz - s * dz
        return cx * cx + cy * cy + cz * cz <= self._goal_radius2

    def _path_reaches_goal(self, p0: np.ndarray, p1: np.ndarray) -> bool:
        d = p1 - p0
        rel = self._goal - p0
        dd = (d * d).sum(axis=1)
        s = np.clip((rel * d).sum(axis=1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        closest = rel - s[:, None] * d
        return bool(((closest * closest).sum(axis=1) <= self._goal_radius2).any())

    def _clearance(self) -> float:
        return self._contact.point_clearance(self.state[:3], self._planar)

    def _observation(self, ranges: np.ndarray) -> np.ndarray:
        # one list of floats and one copy: slice assignments cost ~1 us each on this size
        s, d, b = self.state.tolist(), self._dim, _OBS_BOUND
        g = self.scenario.world.goal
        raw = [g[a] - s[a] for a in range(d)]
        vel, goal = s[3:3 + d], [min(max(x, -b), b) for x in raw]
        mode = [0.0] * self.vehicle.n_modes
        mode[self._mode] = 1.0
        head = (vel + [math.hypot(s[3], s[4])] + goal
                + [min(math.sqrt(sum(x * x for x in raw)), b)]
                + self.previous_velocity[:d].tolist() + mode + [float(m) for m in self._mask])
        obs = self._obs
        obs[: len(head)] = head
        obs[len(head):] = ranges
        return obs.copy()
