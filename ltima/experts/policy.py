"""The MILP expert as a policy, and closed-loop flights through the environment.

Policies share one interface: ``act(observation, env) -> action`` with ``env`` the (unwrapped)
:class:`~ltima_gym.env.LTIMAEnv`; the expert reads the env's state and world, learned policies
read the observation. ``reset()`` starts a new episode.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ltima.experts.cost_to_go import require_plannable
from ltima.experts.milp import Formulation
from ltima.experts.strategies import (
    Plan,
    PlannerConfig,
    shifted_binaries,
    shifted_rows,
    solve_receding_horizon,
    spend,
)
from ltima_gym.env import LTIMAEnv, unwrapped
from ltima_gym.trajectory import Trajectory
from ltima_gym.vehicle import Vehicle
from ltima_gym.world import World

__all__ = ["Policy", "MILPExpert", "ExpertDecision", "fly", "summarize", "decision_sequence",
           "maneuver_sequence", "SEEDED_SHARE"]

SEEDED_SHARE = 0.5
"""Share of the decision's node budget the lazy solve seeded with the previous plan's
obstacle-steps gets; if it finds no plan in it, the rest goes to the model with every reachable
obstacle-step's rows (``obstacle_rows="reachable"``, the same optimum in one solve). The seeded
lazy model is usually the faster, not always: on two hard-street states it took 0.75 s and
0.9-1.25 s, the reachable model 0.26 s and 0.35 s."""


class Policy(Protocol):
    """What flies an env: ``act(observation, env) -> {"maneuver": int, "velocity": (D,)}``.

    The evaluation also reads, where a policy has them (all optional): ``reset()`` at the start
    of every episode; ``name`` (str, what it is reported as); ``fell_back`` and ``by_expert``
    (bool, after each ``act``: the step came from a fallback, from the MILP expert); and
    ``predict(observations, masks, extra=None) -> (choices, commands)`` on batches, for the
    agreement with the expert on its own states."""

    def act(self, observation: np.ndarray, env: LTIMAEnv) -> dict[str, Any]: ...


@dataclass
class ExpertDecision:
    """What the expert did at one decision step, and why."""

    action: dict[str, Any]
    plan: Plan
    fallback: str | None = None
    """None when the action is the first step of a fresh plan; else which fallback and why."""
    model: Formulation | None = None
    """The solved model the plan came from, where the expert keeps them (``keep_models``)."""


@dataclass
class MILPExpert:
    """Receding-horizon MILP expert (eq. 40): re-plan at every step, apply the first step.

    When a solve fails (infeasible, no incumbent in time, solver error) it never raises: it
    applies the next step of the previous plan if that plan predicted the current state, else
    it brakes (velocity command 0, which the environment saturates to the mode's deceleration
    limits), and says so in ``last.fallback``.
    """

    vehicle: Vehicle
    config: PlannerConfig = field(default_factory=PlannerConfig)
    keep_models: bool = False
    """Keep each decision's solved model in ``last.model`` (its strategy is read from it,
    :mod:`ltima.experts.binaries`); off, the model is dropped after the solve."""
    last: ExpertDecision | None = field(default=None, init=False)
    _previous: Plan | None = field(default=None, init=False, repr=False)
    _offset: int = field(default=0, init=False, repr=False)

    def reset(self) -> None:
        self.last, self._previous, self._offset = None, None, 0

    @property
    def fell_back(self) -> bool:
        """Whether the last action came from a fallback rather than a fresh plan."""
        return self.last is not None and self.last.fallback is not None

    @property
    def hit_backstop(self) -> bool:
        """Whether the wall-clock backstop, not the work budget, cut the last decision short
        (then the decision may differ on another machine or under another load)."""
        return self.last is not None and self.last.plan.backstop

    def act(self, observation: np.ndarray | None, env: LTIMAEnv) -> dict[str, Any]:
        env = unwrapped(env)
        return self.decide(env.state, env.previous_velocity, env.world).action

    def decide(
        self, state: np.ndarray, previous_velocity: np.ndarray, world: World
    ) -> ExpertDecision:
        """Plan from any state (so it can label states another policy visited).

        Raises ``ValueError`` for a world the expert cannot plan in (too many obstacles); every
        other failure becomes a fallback decision."""
        require_plannable(world)
        cfg = self.config
        warm: dict[str, float] | None = None
        rows: set[tuple[str, int, int]] = set()
        if self._previous is not None and self._previous.ok:
            rows = shifted_rows(self._previous.constrained, cfg.horizon)
            if cfg.warm_start:
                warm = shifted_binaries(self._previous.binaries, cfg.horizon)
        model = None
        try:
            plan, model = self._plan(state, previous_velocity, world, warm, rows)
        except Exception as err:  # never into the caller's control loop
            plan = Plan("receding_horizon", "error", None, None, 0.0, 0.0, cfg.backend,
                        f"{type(err).__name__}: {err}")
        if plan.ok:
            self._previous, self._offset = plan, 0
            decision = ExpertDecision(plan.action(0, self.vehicle.planar), plan,
                                      model=model if self.keep_models else None)
        else:
            decision = self._fallback(state, previous_velocity, plan)
        self.last = decision
        return decision

    def _plan(self, state: np.ndarray, previous_velocity: np.ndarray, world: World,
              warm: dict[str, float] | None, rows: set) -> tuple[Plan, Formulation | None]:
        """The seeded lazy solve within :data:`SEEDED_SHARE` of the node budget, then, if it
        spent that without a plan, the reachable model within the rest of the budget (an
        infeasible seeded model proves the full one infeasible: its rows are a subset).
        Returns the plan and the model it was solved in."""
        cfg = self.config
        if not rows:
            return solve_receding_horizon(self.vehicle, world, state, previous_velocity, cfg,
                                          warm)
        seeded_cfg = cfg if cfg.node_limit is None else dataclasses.replace(
            cfg, node_limit=max(int(cfg.node_limit * SEEDED_SHARE), 2))
        plan, model = solve_receding_horizon(self.vehicle, world, state, previous_velocity,
                                             seeded_cfg, warm, rows)
        if plan.ok or plan.status not in ("no_solution", "error") or (
                plan.backstop and plan.build_time + plan.solve_time >= cfg.time_limit):
            return plan, model
        rest = dataclasses.replace(spend(cfg, plan), obstacle_rows="reachable")
        full, model = solve_receding_horizon(self.vehicle, world, state, previous_velocity,
                                             rest, warm)
        full.build_time += plan.build_time
        full.solve_time += plan.solve_time
        full.nodes += plan.nodes
        full.backstop |= plan.backstop
        full.message = (f"seeded solve: {plan.status} ({plan.message}); reachable model: "
                        f"{full.message}")
        return full, model

    def _fallback(self, state: np.ndarray, previous_velocity: np.ndarray,
                  plan: Plan) -> ExpertDecision:
        prev, k = self._previous, self._offset + 1
        if prev is not None and prev.ok and k < len(prev.maneuvers):
            assert prev.states is not None  # (an ok plan has its states)
            predicted = prev.states[k]
            man = prev.maneuvers[k]
            entry_ok = man is None or self.vehicle.entry_violation(
                state, previous_velocity, man) is None
            if np.allclose(predicted, state, atol=1e-3) and entry_ok:
                self._offset = k
                return ExpertDecision(prev.action(k, self.vehicle.planar), plan,
                                      f"solve {plan.status}: step {k} of the previous plan")
        self._previous = None
        dim = 2 if self.vehicle.planar else 3
        return ExpertDecision({"maneuver": 0, "velocity": np.zeros(dim, dtype=np.float32)}, plan,
                              f"solve {plan.status}: braking")


def fly(env: LTIMAEnv, expert: MILPExpert, seed: int | None = None,
        max_steps: int = 200) -> Trajectory:
    """Fly one episode of ``env`` with ``expert`` in closed loop; the trajectory records the
    solve time and status of every step (``solve_time``, ``solve_status``, ``fallback``)."""
    env = unwrapped(env)
    obs, _ = env.reset(seed=seed)
    expert.reset()
    assert env.trajectory is not None  # (reset made it)
    for _ in range(max_steps):
        decision = expert.decide(env.state, env.previous_velocity, env.world)
        obs, _, terminated, truncated, _ = env.step(decision.action)
        plan = decision.plan
        env.trajectory.steps[-1].extra.update({
            "solve_time": plan.solve_time,
            "build_time": plan.build_time,
            "solve_status": plan.status,
            "solve_message": plan.message,
            "fallback": decision.fallback,
            "nodes": plan.nodes,
            "backstop": plan.backstop,
        })
        if terminated or truncated:
            break
    return env.trajectory


def maneuver_sequence(trajectory: Trajectory, vehicle: Vehicle) -> list[int | None]:
    """Per flown step the maneuver index in ``vehicle.maneuvers``, or None for an LTI step (what
    :func:`ltima.experts.strategies.shortest_time_plan` takes as an incumbent)."""
    names = [m.name for m in vehicle.maneuvers]
    return [None if s.maneuver is None else names.index(s.maneuver) for s in trajectory.steps]


def decision_sequence(labels: Iterable[str]) -> str:
    """``"cruise x2 > split-S > cruise x7"``: runs of equal step labels, counted."""
    runs: list[list] = []
    for label in labels:
        if runs and runs[-1][0] == label:
            runs[-1][1] += 1
        else:
            runs.append([label, 1])
    return " > ".join(f"{name}" + (f" x{n}" if n > 1 else "") for name, n in runs)


def summarize(trajectory: Trajectory) -> dict[str, Any]:
    """Decision sequence, arrival, clearance and solve times of a flown trajectory."""
    solve = [s.extra.get("solve_time", math.nan) for s in trajectory.steps]
    return {
        "scenario": trajectory.scenario,
        "decisions": decision_sequence(s.maneuver if s.maneuver is not None else s.mode
                                       for s in trajectory.steps),
        "arrived": trajectory.arrived,
        "collided": trajectory.collided,
        "arrival_time": trajectory.arrival_time,
        "min_clearance": trajectory.min_clearance(),
        "solve_median": float(np.median(solve)) if solve else math.nan,
        "solve_max": float(np.max(solve)) if solve else math.nan,
        "fallbacks": sum(1 for s in trajectory.steps if s.extra.get("fallback")),
        "backstops": sum(1 for s in trajectory.steps if s.extra.get("backstop")),
    }
