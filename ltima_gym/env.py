"""The LTI-maneuver automaton as a Gymnasium environment."""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ltima_gym import kernel
from ltima_gym.scenarios import (
    PAPER_SCENARIOS,
    Scenario,
    load_scenario,
    paper_scenario,
    random_street,
)
from ltima_gym.trajectory import StepRecord, Trajectory
from ltima_gym.vehicle import XCELL, Vehicle
from ltima_gym.world import inverse_directions

__all__ = ["LTIMAEnv", "RewardWeights", "GENERATORS", "street_generator", "unwrapped",
           "check_seed", "require_positive_number"]

_OBS_BOUND = kernel.OBS_BOUND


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


def check_reset_options(options: Any) -> None:
    """``reset(options=...)`` takes None or a dict whose only key is ``"scenario"``."""
    if options is None:
        return
    if not isinstance(options, dict):
        raise ValueError(f"reset options must be a dict (e.g. {{'scenario': 'paper3'}}) or None, "
                         f"got {type(options).__name__}")
    unknown = sorted(set(options) - {"scenario"})
    if unknown:
        raise ValueError(f"reset has no option {', '.join(map(repr, unknown))}; the only one is "
                         f"'scenario'")


GENERATORS = ("random", "hard", "mixed")
"""The scenario names that draw a new street at every reset."""


def street_generator(kind: str, random_options: dict[str, Any] | None = None
                     ) -> Callable[[np.random.Generator], Scenario]:
    """The street source of scenario ``kind`` (one of :data:`GENERATORS`): ``random_street``
    (with ``random_options``), ``hard_street``, or either with equal probability."""
    from ltima_gym.hard_set import hard_street

    options = dict(random_options or {})
    if kind == "random":
        return lambda rng: random_street(rng, **options)
    if kind == "hard":
        return hard_street
    if kind == "mixed":
        return lambda rng: (hard_street(rng) if rng.random() < 0.5
                            else random_street(rng, **options))
    raise ValueError(f"a street generator is one of {GENERATORS}, not {kind!r}")


def _generated(source: Callable[[np.random.Generator], Any], rng: np.random.Generator) -> Scenario:
    """``source(rng)``, refused unless it is a :class:`Scenario`."""
    sc = source(rng)
    if not isinstance(sc, Scenario):
        raise ValueError(f"the scenario function {getattr(source, '__name__', source)!r} returned "
                         f"{type(sc).__name__}, not a Scenario")
    return sc


_REWARD_PARTS = ("time", "goal", "collision", "progress")
"""The named reward components of ``info["rewards"]``."""

class LTIMAEnv(gym.Env):
    """Fly the X-Cell LTI-maneuver automaton down a street to a goal, as fast as possible.

    ## Description
    The vehicle of Schouwenaars et al. (AIAA JACIC 2004): velocity-controlled LTI modes (hover,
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
    says why ("" when nothing was rejected). The command saturates as a velocity controller would (see
    :class:`~ltima_gym.vehicle.Vehicle`): radially to ``v_max``, then the velocity change is
    scaled down until the acceleration fits the mode's two-circle profile; ``info["command"]`` is
    the command applied (NaN during a maneuver, which takes none). NaN, wrong shapes or values
    outside the box raise ``ValueError``. ``reset`` and every ``step`` return the same info keys
    with the same types (what Minari's ``DataCollector(record_infos=True)`` needs):
    ``info["maneuver"]`` is the maneuver's name or "" for an LTI step.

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
    scenario file path, or a street drawn from a seeded generator at every reset: ``"random"``
    (:func:`~ltima_gym.scenarios.random_street`), ``"hard"``
    (:func:`~ltima_gym.hard_set.hard_street`) or ``"mixed"`` (either, with equal probability),
    or by a function of the env's ``np_random`` that returns a :class:`Scenario` (a curriculum).
    ``reset(options={"scenario": ...})`` switches scenario for one episode.

    ## Episode End
    Terminated on arrival (the path passes within ``goal_radius`` of the goal, to the 1e-6 m
    ``CONTACT_TOLERANCE``, so the MILP's arrival and the env's agree) or collision (the
    path enters an enlarged obstacle or wall when ``collision_on="margin"``, the default; the
    obstacle itself when ``"contact"``). Truncated once ``max_time`` seconds have elapsed.

    ## Arguments
    ``scenario``, ``vehicle`` (default :data:`XCELL`), ``max_time`` [s], ``n_rays``,
    ``ray_range`` [m], ``reward`` (:class:`RewardWeights`), ``collision_on``, ``random_options``
    (keyword arguments of :func:`random_street`), ``render_mode`` ("human", "rgb_array").

    ## Version History
    * v0: initial release. In 0.2.0 the info dict became the same at reset and at every step,
      with no None values ("" for no maneuver or rejection, NaN commands during a maneuver).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}
    action_space: spaces.Dict
    observation_space: spaces.Box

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
        require_positive_number(max_time, "max_time", "s")
        require_positive_number(ray_range, "ray_range", "m")
        if not (isinstance(n_rays, int) and not isinstance(n_rays, bool) and n_rays >= 0):
            raise ValueError(f"n_rays must be an integer >= 0, got {n_rays!r}")
        if isinstance(reward, dict):  # gym.make(..., reward={"time": 1}) and the like
            allowed = [f.name for f in dataclasses.fields(RewardWeights)]
            unknown = sorted(set(reward) - set(allowed))
            if unknown:
                raise ValueError(f"reward has no component {', '.join(map(repr, unknown))}; "
                                 f"the components are {allowed}")
            reward = RewardWeights(**reward)
        if reward is not None and not isinstance(reward, RewardWeights):
            raise ValueError(f"reward must be a RewardWeights or a dict of its components, got "
                             f"{type(reward).__name__}")
        if random_options is not None:
            if not isinstance(random_options, dict):
                raise ValueError(f"random_options must be a dict of random_street's arguments, "
                                 f"got {type(random_options).__name__}")
            allowed = [p for p in inspect.signature(random_street).parameters if p != "rng"]
            unknown = sorted(set(random_options) - set(allowed))
            if unknown:
                raise ValueError(f"random_options: random_street has no argument "
                                 f"{', '.join(map(repr, unknown))}; it takes {allowed}")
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
        self._mask_slice = self.observation_slices["maneuvers"]
        self._ray_inv = inverse_directions(self._ray_dirs)
        self._contact_only = collision_on == "contact"
        self._path = np.zeros((max([m.n_samples for m in vehicle.maneuvers], default=0) + 2, 3))
        self.observation_space = spaces.Box(-_OBS_BOUND, _OBS_BOUND, (self._obs_size,), np.float32)
        self.maneuver_names: tuple[str, ...] = ("none",) + tuple(m.name for m in vehicle.maneuvers)
        self.scenario: Scenario | None = None
        self.state = np.zeros(6)
        self.previous_velocity = np.zeros(3)
        self.t = 0.0
        self.trajectory: Trajectory | None = None
        self._renderer: Any = None
        self._ended: str | None = None
        """How the episode ended ("arrived", "collided"), None while it runs."""

    # -- scenarios ----------------------------------------------------------------------------
    def _scenario_factory(self, scenario: Any) -> Callable[[np.random.Generator], Scenario]:
        if isinstance(scenario, Scenario):
            return lambda rng: scenario
        if isinstance(scenario, str) and scenario in GENERATORS:
            return street_generator(scenario, self._random_options)
        if isinstance(scenario, str) and scenario in PAPER_SCENARIOS:
            fixed = paper_scenario(scenario)
            return lambda rng: fixed
        if isinstance(scenario, (str, Path)):
            fixed = load_scenario(scenario)
            return lambda rng: fixed
        if callable(scenario):
            return lambda rng: _generated(scenario, rng)
        raise ValueError(f"scenario must be a preset name (paper1..paper6), 'random', 'hard', "
                         f"'mixed', a Scenario, a path to a scenario file or a function of a "
                         f"numpy Generator returning a Scenario, got {scenario!r}")

    @property
    def world(self):
        if self.scenario is None:
            raise RuntimeError("call reset() before reading the world")
        return self.scenario.world

    # -- Gymnasium API ------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        check_seed(seed)
        super().reset(seed=seed)
        check_reset_options(options)
        source = self._scenario_source
        if options and "scenario" in options:
            source = self._scenario_factory(options["scenario"])
        scenario = source(self.np_random)
        state = np.array(scenario.start_state, dtype=float)
        if self.vehicle.planar:
            if state[2] != 0.0 or state[5] != 0.0:
                raise ValueError(f"scenario {scenario.name!r}: a planar vehicle needs z = vz = 0 "
                                 f"at the start, got z={state[2]}, vz={state[5]}")
            if scenario.world.goal[2] != 0.0:
                raise ValueError(f"scenario {scenario.name!r}: a planar vehicle flies at z = 0, "
                                 f"so it can never reach a goal at z = {scenario.world.goal[2]}")
        self.vehicle.mode_of(state)  # raises if the start speed lies in no mode
        self.scenario = scenario
        self._ended = None
        self._world_packed = scenario.world.packed
        self.state = state
        self.previous_velocity = state[3:6].copy()
        self.t = 0.0
        self.trajectory = Trajectory(scenario.name, scenario.world)
        self.trajectory.final_state = state
        modes, params, table = self.vehicle.packed[:3]
        mode, clearance = kernel.observe(modes, params, table, *self._world_packed,
                                         self._ray_inv, self.ray_range, state,
                                         self.previous_velocity, self._obs)
        goal = np.asarray(scenario.world.goal)
        self._potential = -float(np.linalg.norm(goal - state[:3])) / self.vehicle.v_max
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), self._info(0.0, 0.0, self.vehicle.modes[mode].name, "", "",
                                            None, 0.0, dict.fromkeys(_REWARD_PARTS, 0.0), 0.0,
                                            clearance, False, False)

    def step(self, action: dict[str, Any]) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.scenario is None:
            raise RuntimeError("call reset() before step()")
        if self._ended is not None:
            raise RuntimeError(f"the episode ended ({self._ended} at t = {self.t:g} s); call "
                               f"reset() before stepping again")
        maneuver, (cx, cy, cz) = self.parse_action(action)
        vehicle, state, previous = self.vehicle, self.state, self.previous_velocity
        nxt, applied = np.empty(6), np.empty(3)
        (flown, scale, executed, n_path, duration, margin_hit, collided, arrived, distance,
         clearance) = kernel.env_step(*vehicle.packed, *self._world_packed, self._ray_inv,
                                      self.ray_range, self._contact_only, state, previous,
                                      maneuver, cx, cy, cz, nxt, applied, self._path, self._obs)
        if flown < 0:
            vehicle.mode_of(state)  # raises: the speed lies in no mode
            raise AssertionError("the kernel and Vehicle.mode_of disagree on the mode")
        rejected = None
        path: np.ndarray | None
        command: np.ndarray | None = applied  # None for a maneuver's step
        if executed < 0:
            path = None
            if maneuver > 0:
                rejected = vehicle.entry_violation(state, previous, maneuver - 1)
        else:
            path, command, scale = self._path[:n_path].copy(), None, 1.0

        potential_before = self._potential
        self._potential = -distance / vehicle.v_max
        self.previous_velocity = state[3:6]
        self.state = nxt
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
        if terminated:
            self._ended = "collided" if collided else "arrived"

        traj = self.trajectory
        assert traj is not None  # (set by reset)
        mode_name = vehicle.modes[flown].name
        maneuver_name = None if executed < 0 else vehicle.maneuvers[executed].name
        traj.steps.append(StepRecord(t0, state, mode_name, maneuver_name, command, duration,
                                     nxt, path))
        traj.final_state = nxt
        traj.collided = collided
        if arrived:
            traj.arrived, traj.arrival_time = True, self.t
        info = self._info(self.t, duration, mode_name, maneuver_name or "", rejected or "",
                          command, 1.0 - scale, components, float(margin_hit), clearance,
                          arrived, collided)
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), float(reward), terminated, truncated, info

    def _info(self, t: float, duration: float, mode: str, maneuver: str, rejected: str,
              command: np.ndarray | None, saturation: float, rewards: dict[str, float],
              cost: float, clearance: float, arrived: bool, collided: bool) -> dict[str, Any]:
        """The info dict of reset and step: the same keys and types every time."""
        cmd = np.full(3, np.nan) if command is None else np.asarray(command, float)
        return {"t": float(t), "duration": float(duration), "mode": mode, "maneuver": maneuver,
                "maneuver_rejected": rejected, "command": cmd, "saturation": float(saturation),
                "rewards": {k: float(v) for k, v in rewards.items()}, "cost": float(cost),
                "clearance": float(clearance), "arrived": bool(arrived),
                "collided": bool(collided)}

    @property
    def obs_size(self) -> int:
        """Entries of an observation (the Box's one dimension)."""
        return self._obs_size

    @property
    def velocity_dim(self) -> int:
        """Entries of the velocity command: 2 for a planar vehicle, else 3."""
        return self._dim

    def action_masks(self) -> np.ndarray:
        """Which entries of ``Discrete(P + 1)`` can be executed now (0, no maneuver, always)."""
        return np.concatenate([[True], self._obs[self._mask_slice] > 0.5])

    def render(self) -> np.ndarray | None:
        if self.trajectory is None:
            raise gym.error.ResetNeeded("call reset() before render(): there is no flight yet")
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
    def parse_action(self, action: Any) -> tuple[int, tuple[float, float, float]]:
        """``(maneuver index, (cx, cy, cz) [m/s])`` of a hybrid action, or a ``ValueError`` that
        says what was wrong (what ``step`` accepts)."""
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
        # numbers only: a string "15" is not [1, 5], True is not 1 m/s, a set has no order
        if isinstance(velocity, np.ndarray):
            comps = velocity.tolist() if velocity.dtype.kind in "iuf" else None
        else:
            comps = list(velocity) if isinstance(velocity, (list, tuple)) else None
        if (comps is None or len(comps) != self._dim or not all(
                isinstance(c, (int, float, np.integer, np.floating))
                and not isinstance(c, (bool, np.bool_)) for c in comps)):
            raise ValueError(f"action['velocity'] must be a list, tuple or array of "
                             f"{self._dim} numbers [m/s], got {velocity!r}")
        vx, vy = float(comps[0]), float(comps[1])
        vz = float(comps[2]) if self._dim == 3 else 0.0
        bound = self.vehicle.v_max * (1 + 1e-6)
        if not (abs(vx) <= bound and abs(vy) <= bound and abs(vz) <= bound):  # False for NaN
            raise ValueError(f"action['velocity'] must be finite and within "
                             f"[-{self.vehicle.v_max}, {self.vehicle.v_max}] m/s, got "
                             f"{np.asarray(velocity).tolist()}")
        return int(maneuver), (vx, vy, vz)


def unwrapped(env: Any) -> LTIMAEnv:
    """The :class:`LTIMAEnv` under any Gymnasium wrappers of ``env`` (``env`` itself if it has
    none)."""
    return cast(LTIMAEnv, env.unwrapped if hasattr(env, "unwrapped") else env)


def require_positive_number(value: Any, name: str, unit: str) -> None:
    """A ``ValueError`` naming ``name`` unless ``value`` is a finite real number > 0 (not a
    bool, not a string)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number > 0 [{unit}], got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if not value > 0:
        raise ValueError(f"{name} must be > 0 {unit}, got {value!r}")


def check_seed(seed: Any) -> None:
    """A ``ValueError`` naming the seed unless it is None or an integer >= 0 (what
    :func:`gymnasium.utils.seeding.np_random` takes)."""
    if seed is None:
        return
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0 or None, got {seed!r}")
