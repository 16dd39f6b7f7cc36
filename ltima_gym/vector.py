"""A hand-vectorised batch of LTI-MA environments for high-throughput learning.

The physics is that of :class:`~ltima_gym.env.LTIMAEnv`, written over arrays of ``num_envs``
envs and read from the same model objects (:class:`~ltima_gym.vehicle.Vehicle`,
:class:`~ltima_gym.world.World`). ``tests/test_vector.py`` holds it to the single env: same
scenarios and actions give the same observations, rewards and episode ends.

What it leaves out: 3-D flight (planar vehicles only), trajectory recording, rendering, the
``"contact"`` collision mode and the per-step ``info`` dictionaries (``info`` holds batched ``t``, ``maneuver_executed`` and the
reward components). Autoreset follows Gymnasium's ``NEXT_STEP`` mode.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space

from ltima_gym.env import LTIMAEnv, RewardWeights
from ltima_gym.scenarios import Scenario
from ltima_gym.vehicle import XCELL, Vehicle
from ltima_gym.world import CONTACT_TOLERANCE, segment_meets

__all__ = ["LTIMAVectorEnv"]

_FAR = 1.0e9  # padding boxes live here, out of every ray's and segment's way


def _disc_exit(ax, ay, cx, cy, radius):
    """Largest ``s >= 0`` with ``|s a - c| <= radius`` (discs that contain the origin)."""
    aa = ax * ax + ay * ay
    ac = ax * cx + ay * cy
    disc = np.maximum(ac * ac - aa * (cx * cx + cy * cy - radius * radius), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(aa > 0, (ac + np.sqrt(disc)) / np.where(aa > 0, aa, 1.0), np.inf)


class LTIMAVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` LTI-MA environments stepped together with numpy.

    Arguments as :class:`LTIMAEnv` (``scenario``, ``vehicle``, ``max_time``, ``n_rays``,
    ``ray_range``, ``reward``, ``random_options``), plus ``num_envs``. Obstacle arrays are padded
    to the largest obstacle count loaded so far (padding boxes sit far away).
    """

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, scenario: Any = "random", vehicle: Vehicle = XCELL,
                 max_time: float = 60.0, n_rays: int = 16, ray_range: float = 60.0,
                 reward: RewardWeights | None = None, random_options: dict | None = None,
                 max_episode_steps: int | None = None, render_mode: str | None = None) -> None:
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("LTIMAVectorEnv does not render; use LTIMAEnv(render_mode=...)")
        if max_episode_steps is not None and not (
                isinstance(max_episode_steps, int) and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps must be an integer >= 1 or None, got "
                             f"{max_episode_steps!r}")
        self.max_episode_steps = max_episode_steps
        """Also truncate after this many steps (what ``gymnasium.make``'s TimeLimit does)."""
        # the single env validates the arguments and owns the spaces and scenario source
        self._proto = LTIMAEnv(scenario, vehicle, max_time, n_rays, ray_range, reward,
                               "margin", random_options)
        self.num_envs = num_envs
        self.vehicle = vehicle
        self.single_action_space = self._proto.action_space
        self.single_observation_space = self._proto.observation_space
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        B = num_envs
        self._dim = 2 if vehicle.planar else 3
        self._rays = self._proto._ray_dirs[:, :2]  # (K, 2)
        with np.errstate(divide="ignore"):
            self._ray_inv = np.where(self._rays == 0, 1e200, 1.0 / np.where(
                self._rays == 0, 1.0, self._rays))
        self.state = np.zeros((B, 6))
        self.previous_velocity = np.zeros((B, 3))
        self.t = np.zeros(B)
        self._steps = np.zeros(B, dtype=int)
        self.scenarios: list[Scenario | None] = [None] * B
        self._box = np.full((4, B, 0), _FAR)      # enlarged (contact-shrunk): lo_x lo_y hi_x hi_y
        self._band = np.zeros((B, 2))
        self._goal = np.zeros((B, 3))
        self._goal_r2 = np.zeros(B)
        self._autoreset = np.zeros(B, dtype=bool)
        if not vehicle.planar:
            raise ValueError("LTIMAVectorEnv supports planar vehicles only (the paper's case)")
        modes = vehicle.modes
        self._ranges = np.array(vehicle._cache["ranges"])  # (L, 2)
        axes = vehicle._cache["axes"]  # per mode, per axis: (apv, bp, avv, bv)
        if any(a[0] != a[1] for a in axes):
            raise ValueError("LTIMAVectorEnv needs the same planar dynamics on x and y (eq. 19)")
        self._coef = np.array([a[0] for a in axes])
        self._circles = np.array([m.circles[:2] for m in modes])
        self._along = np.array([m.circles[2] for m in modes])
        self._a_max = np.array([m.a_max for m in modes])
        self._a_min = np.array([m.a_min for m in modes])
        mans = vehicle.maneuvers
        self._maps = [m.affine_map(True) for m in mans]
        self._paths = [m.path_maps(True) for m in mans]
        self._man_dur = np.array([m.duration for m in mans])
        self._man_vin = np.array([m.v_in for m in mans])
        self._man_tol = np.array([[m.speed_tolerance, m.accel_tolerance, m.climb_tolerance]
                                  for m in mans])
        self._n_path = (mans[0].n_samples + 2) if mans else 2
        if any(m.n_samples + 2 != self._n_path for m in mans):
            raise ValueError("LTIMAVectorEnv needs the same number of path samples per maneuver")

    # -- resets -------------------------------------------------------------------------------
    def _load(self, i: int, options: dict | None) -> None:
        proto = self._proto
        source = proto._scenario_source
        if options and "scenario" in options:
            source = proto._scenario_factory(options["scenario"])
        sc = source(self.np_random)
        w = sc.world
        geo = w.geometry
        k = geo.n
        if k > self._box.shape[2]:  # grow the padding for everyone
            pad = np.full((4, self.num_envs, k - self._box.shape[2]), _FAR)
            pad[2:] += 1.0
            self._box = np.concatenate([self._box, pad], axis=2)
        self.vehicle.mode_of(sc.start_state)
        self._box[:2, i], self._box[2:, i] = _FAR, _FAR + 1.0
        straddle = np.flatnonzero((geo.lo_in[:, 2] < 0.0) & (geo.hi_in[:, 2] > 0.0))
        self._box[0:2, i, straddle] = geo.lo_in[straddle, :2].T  # planar flight at z = 0
        self._box[2:4, i, straddle] = geo.hi_in[straddle, :2].T
        self._band[i] = geo.band
        self._goal[i] = w.goal
        self._goal_r2[i] = w.goal_radius ** 2
        self.scenarios[i] = sc
        self.state[i] = sc.start_state
        self.previous_velocity[i] = sc.start_state[3:6]
        self.t[i] = 0.0
        self._steps[i] = 0

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(
                seed if isinstance(seed, int) else seed[0])
        elif not hasattr(self, "_np_random") or self._np_random is None:
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random()
        for i in range(self.num_envs):
            self._load(i, options)
        self._autoreset[:] = False
        return self._observe(), {}

    # -- the batched automaton ----------------------------------------------------------------
    def step(self, actions: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        B, veh = self.num_envs, self.vehicle
        man = np.asarray(actions["maneuver"]).reshape(-1)
        cmd = np.asarray(actions["velocity"], dtype=float).reshape(B, -1)
        if man.shape != (B,) or cmd.shape != (B, self._dim):
            raise ValueError(f"actions need maneuver shape ({B},) and velocity ({B}, "
                             f"{self._dim}), got {man.shape} and {cmd.shape}")
        if not (np.all((man >= 0) & (man <= veh.n_maneuvers)) and np.all(
                np.abs(cmd) <= veh.v_max * (1 + 1e-6))):  # False for NaN
            raise ValueError(f"maneuver must be in [0, {veh.n_maneuvers}] and velocity finite "
                             f"within +-{veh.v_max} m/s")
        s, pv = self.state, self.previous_velocity
        vx, vy = s[:, 3], s[:, 4]
        # -- LTI step with saturation (Vehicle.lti_step) --
        cx, cy = cmd[:, 0].copy(), cmd[:, 1].copy()
        norm = np.hypot(cx, cy)
        over = norm > veh.v_max
        cx[over] *= veh.v_max / norm[over]
        cy[over] *= veh.v_max / norm[over]
        speed = np.hypot(vx, vy)
        best_scale = np.full(B, -1.0)
        best = np.zeros(B, dtype=int)
        safe = np.where(speed > 0, speed, 1.0)
        for l in range(veh.n_modes):
            app, bp, avv, bv = self._coef[l]
            ax, ay = ((avv - 1.0) * vx + bv * cx) / veh.dt, ((avv - 1.0) * vy + bv * cy) / veh.dt
            alpha, beta = self._circles[l]
            ex, ey = (vx / safe, vy / safe) if self._along[l] else (-vy / safe, vx / safe)
            lens = np.minimum.reduce([_disc_exit(ax, ay, alpha * ex, alpha * ey, beta),
                                      _disc_exit(ax, ay, -alpha * ex, -alpha * ey, beta),
                                      _disc_exit(ax, ay, 0.0, 0.0, self._a_max[l])])
            slow = _disc_exit(ax, ay, 0.0, 0.0, self._a_min[l])
            scale = np.minimum(1.0, np.where(speed < veh.v_floor, slow, lens))
            ok = (self._ranges[l, 0] <= speed) & (speed <= self._ranges[l, 1])
            take = ok & (scale > best_scale)
            best = np.where(take, l, best)
            best_scale = np.where(take, scale, best_scale)
        app, bp, avv, bv = self._coef[best].T
        sat = best_scale < 1.0
        k = best_scale
        cx = np.where(sat, (1 - k) * (1 - avv) * vx / bv + k * cx, cx)
        cy = np.where(sat, (1 - k) * (1 - avv) * vy / bv + k * cy, cy)
        nxt = np.zeros_like(s)
        nxt[:, 0] = s[:, 0] + app * vx + bp * cx
        nxt[:, 1] = s[:, 1] + app * vy + bp * cy
        nxt[:, 3] = avv * vx + bv * cx
        nxt[:, 4] = avv * vy + bv * cy
        duration = np.full(B, veh.dt)
        path = np.repeat(nxt[:, None, :2], self._n_path, axis=1)
        path[:, 0] = s[:, :2]
        # -- maneuvers (eq. 33, 34-35, 37) --
        executed = np.zeros(B, dtype=bool)
        for m in range(veh.n_maneuvers):
            entry = (man == m + 1) & self._entry_ok(m, s, pv)
            if not entry.any():
                continue
            C, d = self._maps[m]
            big, small = self._paths[m]
            x = s[entry]
            nxt[entry] = x @ C.T + d
            inner = np.einsum("jrc,bc->bjr", big[:, :2], x[:, :5]) + small[None, :, :2]
            path[entry, 1:-1] = inner
            path[entry, -1] = nxt[entry, :2]
            duration[entry] = self._man_dur[m]
            executed |= entry
        # -- collision along the polyline (enlarged boxes and walls) --
        p0, p1 = path[:, :-1], path[:, 1:]                       # (B, S, 2)
        d = p1 - p0
        with np.errstate(divide="ignore"):
            inv = np.where(d == 0, 1e200, 1.0 / np.where(d == 0, 1.0, d))
        enter, leave = self._slabs(p0[..., 0], p0[..., 1], inv[..., 0], inv[..., 1])
        hit_box = segment_meets(enter, leave).any(axis=(1, 2))
        y = path[:, :, 1]
        hit_wall = ((y < self._band[:, :1] - CONTACT_TOLERANCE)
                    | (y > self._band[:, 1:] + CONTACT_TOLERANCE)).any(axis=1)
        collided = hit_box | hit_wall
        # -- arrival along the polyline --
        rel = self._goal[:, None, :2] - p0
        dd = (d * d).sum(-1)
        frac = np.clip((rel * d).sum(-1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        close = rel - frac[..., None] * d
        gap2 = (close * close).sum(-1) + self._goal[:, None, 2] ** 2  # planar flight at z = 0
        arrived = (gap2 <= self._goal_r2[:, None]).any(axis=1) & ~collided
        # -- rewards, ends --
        w = self._proto.reward_weights
        dist0 = np.linalg.norm(s[:, :3] - self._goal, axis=1)
        dist1 = np.linalg.norm(nxt[:, :3] - self._goal, axis=1)
        progress = (dist0 - dist1) / veh.v_max
        reward = (-w.time * duration + w.goal * arrived - w.collision * collided
                  + w.progress * progress)
        self.previous_velocity = s[:, 3:6].copy()
        self.state = nxt
        self.t = self.t + duration
        terminated = arrived | collided
        self._steps += 1
        truncated = ~terminated & (self.t >= self._proto.max_time - 1e-9)
        if self.max_episode_steps is not None:
            truncated |= ~terminated & (self._steps >= self.max_episode_steps)
        # -- autoreset (NEXT_STEP): envs that ended last step restart now --
        for i in np.flatnonzero(self._autoreset):
            self._load(i, None)
        if self._autoreset.any():
            r = self._autoreset
            reward = np.where(r, 0.0, reward)
            terminated = terminated & ~r
            truncated = truncated & ~r
            executed = executed & ~r
        self._autoreset = terminated | truncated
        info = {"t": self.t.copy(), "maneuver_executed": executed,
                "rewards": {"time": -duration, "goal": arrived.astype(float),
                            "collision": collided.astype(float), "progress": progress}}
        return self._observe(), reward, terminated, truncated, info

    def _observe(self) -> np.ndarray:
        s, veh, B = self.state, self.vehicle, self.num_envs
        speed = np.hypot(s[:, 3], s[:, 4])
        goal = self._goal[:, :2] - s[:, :2]
        mode = np.zeros((B, veh.n_modes))
        for l in reversed(range(veh.n_modes)):  # the slowest applicable mode, as Vehicle.mode_of
            ok = (self._ranges[l, 0] <= speed) & (speed <= self._ranges[l, 1])
            mode[ok] = 0.0
            mode[ok, l] = 1.0
        avail = np.stack([self._entry_ok(m, s, self.previous_velocity)
                          for m in range(veh.n_maneuvers)], axis=1).astype(float) \
            if veh.n_maneuvers else np.zeros((B, 0))
        # rays (walls and enlarged boxes)
        inv = self._ray_inv[None]                                           # (1, K, 2)
        to_wall = np.maximum((self._band[:, 1:] - s[:, 1:2]) * inv[..., 1],
                             (self._band[:, :1] - s[:, 1:2]) * inv[..., 1])  # (B, K)
        enter, leave = self._slabs(s[:, :1], s[:, 1:2], inv[..., 0], inv[..., 1])
        hits = np.where((enter < leave) & (leave > 0.0), enter, np.inf).min(-1, initial=np.inf)
        ranges = np.clip(np.minimum(to_wall, hits), 0.0, self._proto.ray_range)
        obs = np.concatenate([
            s[:, 3:5], speed[:, None], goal, np.linalg.norm(goal, axis=1, keepdims=True),
            self.previous_velocity[:, :2], mode, avail, ranges], axis=1)
        return np.clip(obs, -1e4, 1e4).astype(np.float32)

    def _entry_ok(self, m: int, s: np.ndarray, pv: np.ndarray) -> np.ndarray:
        """Eq. (34)-(35) within maneuver m's tolerances, per env (``Maneuver.entry_ok``)."""
        spd_tol, acc_tol, climb_tol = self._man_tol[m]
        speed = np.hypot(s[:, 3], s[:, 4])
        return ((np.abs(speed - self._man_vin[m]) <= spd_tol * self._man_vin[m])
                & (np.hypot(s[:, 3] - pv[:, 0], s[:, 4] - pv[:, 1])
                   <= acc_tol * self.vehicle.dt)
                & (np.abs(s[:, 5]) <= climb_tol))

    def _slabs(self, ox: np.ndarray, oy: np.ndarray, ix: np.ndarray,
               iy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Slab test of lines ``(B, R)`` against every env's boxes: ``(enter, leave)``, ``(B, R, n)``.

        Axis by axis on contiguous arrays (reductions over a trailing axis of 2 are slow)."""
        lx, ly, hx, hy = (b[:, None, :] for b in self._box)
        ox, oy, ix, iy = ox[..., None], oy[..., None], ix[..., None], iy[..., None]
        ax1, ax2 = (lx - ox) * ix, (hx - ox) * ix
        ay1, ay2 = (ly - oy) * iy, (hy - oy) * iy
        enter = np.maximum(np.minimum(ax1, ax2), np.minimum(ay1, ay2))
        leave = np.minimum(np.maximum(ax1, ax2), np.maximum(ay1, ay2))
        return enter, leave
