"""What the hybrid PPO adds to the env's own episodes: a reverse curriculum of starts
(:class:`ReverseStarts`) and potential-based shaping by the cost-to-go route length
(:func:`route_potential`, :func:`shaping_reward`; Ng, Harada and Russell 1999)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ltima.experts.cost_to_go import cost_to_go
from ltima_gym.vector import LTIMAVectorEnv

__all__ = ["ReverseStarts", "route_potential", "shaping_reward"]


class ReverseStarts:
    """A reverse curriculum (Florensa et al. 2017) over generated streets: the street is drawn
    by the env's own generator (:func:`ltima_gym.env.street_generator`); while ``level``
    < 1, three in four episodes start at hover at a point of the street's shortest path to the
    goal (:mod:`ltima.experts.cost_to_go`) whose remaining length is uniform in ``[10 m, max(10 m,
    level L)]``, ``L`` the whole path's, if the point clears every margin by 1 m (else the
    street's own start). ``level`` is raised by the trainer."""

    def __init__(self, kind: str, random_options: dict | None = None) -> None:
        from ltima_gym.env import GENERATORS, street_generator

        if kind not in GENERATORS:
            raise ValueError(f"a reverse curriculum needs an env of generated streets (scenario "
                             f"'random', 'hard' or 'mixed'), got scenario {kind!r}")
        self.street = street_generator(kind, random_options)
        self.level = 0.0

    def __call__(self, rng: np.random.Generator):
        sc = self.street(rng)
        if self.level >= 1.0 or rng.random() < 0.25:
            return sc
        path = cost_to_go(sc.world).path(sc.start_state[:2])
        seg = np.hypot(*np.diff(path, axis=0).T)
        left = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])  # remaining length per vertex
        r = rng.uniform(10.0, max(10.0, self.level * left[0]))
        if r >= left[0]:
            return sc
        k = int(np.searchsorted(-left, -r))  # first vertex with remaining < r
        a, b = path[k - 1], path[k]
        p = b + (a - b) * (r - left[k]) / max(seg[k - 1], 1e-12)
        for dx, dy in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)):
            if sc.world.point_collides(np.array([p[0] + dx, p[1] + dy, 0.0])):
                return sc
        start = np.array([p[0], p[1], 0.0, 0.0, 0.0, 0.0])
        return dataclasses.replace(sc, start_state=start, name=f"{sc.name}@{r:.0f}m")


def route_potential(vec: LTIMAVectorEnv, weight: float, v_max: float,
                    envs: np.ndarray | None = None) -> np.ndarray:
    """``Phi = -weight * L / v_max`` of the envs ``envs`` (all by default) in their current
    state, ``L`` [m] the shortest-path length from the position to the goal around the enlarged
    obstacles."""
    idx = np.arange(vec.num_envs) if envs is None else np.flatnonzero(envs)
    phi = np.zeros(len(idx))
    for j, i in enumerate(idx):
        phi[j] = cost_to_go(vec.scenario(int(i)).world).waypoints(vec.state[i:i + 1, :2])[0, 4]
    return -weight * phi / v_max


def shaping_reward(phi: np.ndarray, phi_next: np.ndarray, terminated: np.ndarray,
                   gamma: float) -> np.ndarray:
    """``gamma Phi(s') - Phi(s)`` with ``Phi(s') = 0`` where the step ``terminated`` (a
    truncated step keeps its ``Phi(s')``: the episode would have gone on)."""
    return gamma * np.where(terminated, 0.0, phi_next) - phi
