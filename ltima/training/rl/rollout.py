"""The hybrid PPO's rollouts: the inputs the networks read, the running return scale, the
rollout storage and its collection, and generalised advantage estimation (SB3 keeps the same
pieces apart: ``collect_rollouts``, ``RolloutBuffer``, ``compute_returns_and_advantage``)."""

from __future__ import annotations

import math

import numpy as np
import torch

from ltima.training.common.envs import observation_masks
from ltima.training.common.features import feature_inputs
from ltima_gym.vector import LTIMAVectorEnv

__all__ = ["ReturnScale", "policy_inputs", "random_rollout_stats", "gae"]


class ReturnScale:
    """Running deviation of the discounted return (CleanRL's ``NormalizeReward``)."""

    def __init__(self, n: int, gamma: float) -> None:
        self.ret, self.gamma = np.zeros(n), gamma
        self.count, self.mean, self.var = 1e-4, 0.0, 1.0

    def __call__(self, reward: np.ndarray, done: np.ndarray) -> np.ndarray:
        self.ret = self.ret * self.gamma + reward
        b_mean, b_var, b = float(self.ret.mean()), float(self.ret.var()), len(self.ret)
        delta, total = b_mean - self.mean, self.count + b
        self.mean += delta * b / total
        self.var = (self.var * self.count + b_var * b + delta ** 2 * self.count * b / total) / total
        self.count = total
        self.ret[done] = 0.0
        return np.clip(reward / math.sqrt(self.var + 1e-8), -10.0, 10.0)


def policy_inputs(obs: np.ndarray, vec: LTIMAVectorEnv, features: tuple[str, ...],
            envs: np.ndarray | None = None) -> np.ndarray:
    """The actor's and critic's inputs ``(N, O + F)`` of the envs ``envs`` (a boolean mask;
    all by default): the observations and the extra inputs ``features`` computed from each
    env's world and state (float32). ``obs`` must be the envs' current observations (before any
    reset of the finished ones)."""
    idx = np.arange(len(obs)) if envs is None else np.flatnonzero(envs)
    obs = np.asarray(obs, dtype=np.float32)[idx]
    if not features:
        return obs
    extra = [feature_inputs(vec.scenario(int(i)).world, vec.state[i:i + 1, :2], features)
             for i in idx]
    return np.concatenate([obs, np.concatenate(extra)], axis=1)


def random_rollout_stats(vec: LTIMAVectorEnv, spec: dict, seed: int, features: tuple[str, ...] = (),
                          steps: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Mean and deviation of the inputs (observation and ``features``) under uniformly random
    allowed actions."""
    rng = np.random.default_rng(seed + 1)
    dim, v_max = spec["velocity_dim"], spec["v_max"]
    obs, _ = vec.reset(seed=int(rng.integers(2 ** 31)))
    seen = [policy_inputs(obs, vec, features)]
    for _ in range(steps):
        masks = observation_masks(obs, spec)
        choice = np.array([rng.choice(np.flatnonzero(m)) for m in masks], dtype=np.int64)
        cmd = rng.uniform(-v_max, v_max, (vec.num_envs, dim))
        obs, _, terminated, truncated, _ = vec.step({"maneuver": choice, "velocity": cmd})
        done = terminated | truncated
        if done.any():
            obs = vec.reset_done(done)
        seen.append(policy_inputs(obs, vec, features))
    data = np.concatenate(seen)
    return data.mean(0).astype(np.float32), (data.std(0) + 1e-3).astype(np.float32)


def gae(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor,
        next_value: torch.Tensor, next_done: torch.Tensor, gamma: float, gae_lambda: float
        ) -> torch.Tensor:
    """Generalised advantage estimates ``(T, N)`` of a rollout (``dones[t]``: the episode
    ended before step t)."""
    T = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(T)):
        nonterminal = 1.0 - (next_done if t == T - 1 else dones[t + 1])
        nv = next_value if t == T - 1 else values[t + 1]
        delta = rewards[t] + gamma * nv * nonterminal - values[t]
        last = delta + gamma * gae_lambda * nonterminal * last
        adv[t] = last
    return adv
