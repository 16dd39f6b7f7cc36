"""The learned strategy planner: a network ranks the receding-horizon MILP's *strategies* (its
binaries, :mod:`ltima.experts.binaries`) from the state and the world near the vehicle, and the
LP each leaves is solved in rank order; the first feasible plan's first step is flown
(Bertsimas and Stellato's "The Voice of Optimization"; CoCo, Cauligi et al. 2020).

**What is predicted.** A strategy is a merged :func:`~ltima.experts.binaries.canonical` key:
the faces something presses on per obstacle-step, the maneuver per step, eq. (16)'s arrival
step, the safe terminal's speed band and faces, the cost-to-go's cell, node and reach count.
Boxes, cells and nodes are named by their distance rank from the vehicle, so a varying number
of obstacles is a fixed set of heads: the :data:`K_BOXES` nearest boxes, the :data:`K_CELLS`
nearest cells and :data:`K_NODES` nearest nodes, each with its geometry among the inputs; a
face of a box ranked farther, or of a box the key does not name, is left to the LP's lazy rows
(the face its solution lies beyond). Each choice is one categorical head (:class:`Heads`);
candidates are the most probable combinations in order (:func:`k_best`), made consistent (a
plan that arrives at step ``a`` has no terminal choices and no faces from ``a`` on).

**What is flown.** :class:`StrategyPlanner` solves each candidate's LP
(:func:`~ltima.experts.binaries.solve_key`) until one is optimal and keeps every reachable
obstacle-step's rows: that plan satisfies every row of the expert's MILP, the safe terminal
included, so the expert's safety argument carries over. If none of the ``top_k`` is, the
first :data:`REPAIRS` candidates' smaller MILPs are solved
(:func:`~ltima.experts.binaries.solve_partial`: the maneuvers and the named faces kept, the
terminal's choices and the faces of every obstacle-step the key does not name left to branch
and bound; ``repaired``, counted), and if none of those has a plan the MILP expert decides
(``fell_back``, counted). A certified plan that loses more than :data:`QUALITY_SLACK` against
the last plan's progress is checked against the same smaller MILPs, and the cheaper flown.
"""

from __future__ import annotations

import heapq
import json
import math
import re
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ltima.experts.binaries import (
    TERMINAL_ITEMS,
    shift_key,
    solve_key,
    solve_partial,
    strategy_key,
    terminal_ranks,
)
from ltima.experts.cost_to_go import cost_to_go
from ltima.experts.milp import Formulation
from ltima.experts.parametric import WorldLP
from ltima.experts.policy import MILPExpert
from ltima.experts.rows import Infeasible
from ltima.experts.strategies import Plan, PlannerConfig, arrival_steps
from ltima.experts.terminal import REACH_STEPS, braking_bands, terminal_choices
from ltima.training.policies.inference import dense, forward, linear_weights
from ltima.training.policies.net import relu_trunk
from ltima_gym.env import LTIMAEnv, unwrapped
from ltima_gym.vehicle import Vehicle
from ltima_gym.world import World

__all__ = ["Heads", "Context", "strategy_features", "strategy_inputs", "StrategyNet", "k_best", "StrategyPlanner",
           "save_strategy", "load_strategy", "is_strategy_checkpoint", "CHECKPOINT_FORMAT",
           "K_BOXES", "K_CELLS", "K_NODES", "TOP_K", "REPAIRS", "QUALITY_SLACK", "STALL_LIMIT"]

CHECKPOINT_FORMAT = "ltima-strategy/1"
K_BOXES = 8
"""Boxes the predictor sees and names faces of, nearest first."""
K_CELLS = 8
"""Cost-to-go cells it sees and chooses among, nearest first."""
K_NODES = 8
"""Route nodes (besides the goal) it sees and chooses among, nearest first."""
TOP_K = 8
"""Candidates tried before the MILP decides."""
REPAIRS = 2
"""Candidates whose smaller MILP (:func:`~ltima.experts.binaries.solve_partial`) is solved when
no candidate's LP certifies a plan, before the full MILP decides (more gained nothing on
validation hard streets: the candidates differ in little else than the terminal)."""
PROGRESS = 0.1
"""Least drop of the objective [s] from the last plan flown that counts as progress; below it
the last plan's continuation (the shifted key, the terminal rounded) is solved too and flown if
it costs less (the expert's own objective falls by less on about 7 % of its steps)."""
QUALITY_SLACK = 1.0
"""A certified plan that costs more than the last plan flown less one step (the step's ``dt``
came off the arrival) by over this [s], or a first decision's plan that is not the top
candidate's, is checked against the first :data:`REPAIRS` candidates' smaller MILPs and the
cheaper flown: the ranking chose a worse way there. Chosen on validation streets (150 random
and 50 hard, ``street:1000000-149``, ``hard:1000000-49``, against the expert): none, regret p95
22.4 %, mean 4.0 %, mean decision 27.6 ms; 1 s, 12.5 %, 2.3 %, 27.9 ms; 0.75 s, 8.7 %, 1.5 %,
38.4 ms (one candidate's MILP); 0.5 s, 7.7 %, 1.3 %, 73.6 ms."""
STALL_LIMIT = 3
"""Consecutive decisions without progress (:data:`PROGRESS`, the continuation not cheaper
either) after which the MILP decides the next one: a certified LP plan need not bring the
arrival nearer, and a ranking can keep choosing plans that circle (a held-out street hovered
60 s so). Set a priori, not tuned: the expert's own objective falls by less than
:data:`PROGRESS` on about 7 % of its steps, three in a row far more rarely."""
SCALE = 50.0
"""Lengths in the inputs are in units of this [m]."""
_CLIP = 4.0


@dataclass(frozen=True)
class Heads:
    """The categorical choices a strategy is made of, and the key <-> classes maps."""

    horizon: int = 5
    n_maneuvers: int = 3
    n_faces: int = 4
    n_bands: int = 7
    reach_steps: int = REACH_STEPS
    """The terminal's reach count goes to ``reach_steps + 1`` (a checkpoint trained when the
    expert counted fewer keeps its own head: :func:`load_strategy`)."""

    def sizes(self) -> list[tuple[str, int]]:
        """``(name, classes)`` per head; class 0 is "none" (or the LTI step)."""
        T = self.horizon
        out = [("arrival", T + 1), ("band", self.n_bands + 1), ("reach", self.reach_steps + 3),
               ("cell", K_CELLS + 1), ("node", K_NODES + 2)]
        out += [(f"man{i}", self.n_maneuvers + 1) for i in range(T)]
        out += [(f"face{i}_{s}", self.n_faces + 1) for i in range(T) for s in range(K_BOXES)]
        out += [(f"safe{s}", self.n_faces + 1) for s in range(K_BOXES)]
        return out

    @cached_property
    def names(self) -> tuple[str, ...]:
        """The heads' names, in :meth:`sizes`' order."""
        return tuple(n for n, _ in self.sizes())

    @cached_property
    def index(self) -> dict[str, int]:
        """Each head's position in :meth:`sizes`."""
        return {name: j for j, name in enumerate(self.names)}

    def encode(self, key: Sequence[str]) -> tuple[np.ndarray, bool]:
        """The classes of ``key``, and whether the heads say all of it (a box, cell or node
        ranked beyond what they see, or a binary they do not know, is left out; maneuver
        paths' faces are left to the LP's lazy rows and do not count)."""
        index = self.index
        out = np.zeros(len(index), dtype=np.int64)
        whole = True
        for item in key:
            nums = [int(x) for x in re.findall(r"-?\d+", item)]
            head, value = None, 0
            if item.startswith("r_"):
                head, value = "arrival", nums[0]
            elif item.startswith("safe_band_j"):
                head, value = "band", 1 + nums[0]
            elif item.startswith("ctg_reach_t"):
                head, value = "reach", 1 + nums[0]
            elif item.startswith("ctg_cell_r"):
                head, value = ("cell", 1 + nums[0]) if nums[0] < K_CELLS else (None, 0)
            elif item.startswith("ctg_node_r"):
                head, value = ("node", 2 + nums[0]) if nums[0] < K_NODES else (None, 0)
            elif item.startswith("d_"):
                head, value = f"man{nums[0]}", 1 + nums[1]
            elif item.startswith("f_"):
                i, s, j = nums
                head, value = (f"face{i}_{s}", 1 + j) if s < K_BOXES else (None, 0)
            elif item.startswith("safe_face_s"):
                s, h = nums
                head, value = (f"safe{s}", 1 + h) if s < K_BOXES else (None, 0)
            elif item.startswith("g_"):
                continue
            if head is None or head not in index:
                whole = False
                continue
            out[index[head]] = value
        return out, whole

    def decode(self, classes: Sequence[int]) -> tuple[str, ...]:
        """The key of one class per head, made consistent: a plan that arrives at step ``a``
        keeps no terminal choice, no face and no maneuver from step ``a`` on."""
        c = [int(x) for x in classes]
        T, at = self.horizon, self.index
        man, face, safe = at["man0"], at["face0_0"], at["safe0"]  # (faces step by step)
        arrival, band, reach, cell, node = (c[at[n]] for n in
                                            ("arrival", "band", "reach", "cell", "node"))
        a = arrival or T + 1
        out = [f"r_{a}"] if arrival else []
        if not arrival:
            out += [f"safe_band_j{band - 1}"] if band else []
            out += [f"ctg_reach_t{reach - 1}"] if reach else []
            out += [f"ctg_cell_r{cell - 1}"] if cell else []
            out += [f"ctg_node_r{node - 2}"] if node else []
            out += [f"safe_face_s{s}_f{c[safe + s] - 1}" for s in range(K_BOXES)
                    if c[safe + s]]
        for i in range(min(a, T)):
            if c[man + i]:
                out.append(f"d_{i}_{c[man + i] - 1}")
                continue
            row = face + i * K_BOXES
            out += [f"f_{i}_s{s}_{c[row + s] - 1}" for s in range(K_BOXES) if c[row + s]]
        return tuple(sorted(out))


def heads_for(vehicle: Vehicle, config: PlannerConfig) -> Heads:
    """The heads of ``vehicle``'s strategies under ``config`` (planar vehicles)."""
    return Heads(config.horizon, vehicle.n_maneuvers, 4,
                 len(braking_bands(vehicle, config.n_sides)))


@dataclass
class Context:
    """What makes a terminal choice structurally possible at one state: the node classes
    each cell rank sees (1 the goal, ``2 + r`` node rank ``r``), whether it sees the goal (then
    exactly one reach count applies), and the steps at which the plan may arrive."""

    cell_nodes: list[list[int]]
    cell_goal: list[bool]
    arrival: list[int]
    model: Formulation | None = None
    """The state's bare model (no rows): its box ranks name the key's boxes."""


def strategy_features(vehicle: Vehicle, world: World, state: np.ndarray,
                      previous_velocity: np.ndarray, config: PlannerConfig) -> np.ndarray:
    """The predictor's inputs at one state (:func:`strategy_inputs`)."""
    return strategy_inputs(vehicle, world, state, previous_velocity, config)[0]


def strategy_inputs(vehicle: Vehicle, world: World, state: np.ndarray,
                    previous_velocity: np.ndarray, config: PlannerConfig
                    ) -> tuple[np.ndarray, Context]:
    """The predictor's inputs at one state, and its :class:`Context` (lengths over :data:`SCALE`, velocities over
    ``v_max``, relative to the vehicle): velocity, speed, last velocity, the goal, the route
    (its length and first node), the street's edges, which maneuvers can start now; the
    :data:`K_BOXES` nearest boxes (corners, gap), the :data:`K_CELLS` nearest terminal cells
    (centre, half size, whether they see the goal) and :data:`K_NODES` nearest route nodes
    (position, cost), in the ranks the strategy's key uses; a missing one is zeros."""
    f = Formulation(vehicle, world, state, previous_velocity, config.horizon, config.n_sides,
                    config.prune)
    p0, v0 = np.asarray(state[:2], float), np.asarray(state[3:5], float)
    vm, geo, ctg = vehicle.v_max, world.geometry, cost_to_go(world)

    def rel(x: np.ndarray) -> np.ndarray:
        return np.clip((np.asarray(x, float) - p0) / SCALE, -_CLIP, _CLIP)

    goal = np.asarray(world.goal[:2], float)
    first = ctg.first_node(np.asarray(state))
    route = min(float(ctg.value(np.asarray(state))), _CLIP * SCALE * 4) / SCALE
    band = np.clip((np.asarray(geo.band, float) - p0[1]) / SCALE, -_CLIP, _CLIP)
    head = [*(v0 / vm), math.hypot(*v0) / vm, *(np.asarray(previous_velocity[:2]) / vm),
            *rel(goal), float(np.linalg.norm(goal - p0)) / SCALE, route,
            *(rel(ctg.nodes[first]) if first >= 0 else rel(goal)), *band]
    head += [float(vehicle.entry_violation(state, previous_velocity, m) is None)
             for m in range(vehicle.n_maneuvers)]
    boxes = np.zeros((K_BOXES, 6))
    gaps = f.box_gaps()
    for k, r in f.box_ranks().items():
        if r < K_BOXES:
            boxes[r] = [1.0, *rel(geo.lo[k][:2]), *rel(geo.hi[k][:2]), gaps[k] / SCALE]
    cells_x, nodes_x, goal_seen = np.zeros((K_CELLS, 6)), np.zeros((K_NODES, 4)), 0.0
    context = Context([[] for _ in range(K_CELLS)], [False] * K_CELLS,
                      arrival_steps(f, world, config), f)
    try:
        cells, nodes = terminal_choices(f)
    except Infeasible:
        cells, nodes = [], []
    if cells:
        cell_rank, node_rank = terminal_ranks(f, cells, nodes)
        node_class = {j: 1 if r < 0 else 2 + r for j, r in node_rank.items() if r < K_NODES}
        for k, r in cell_rank.items():
            if r < K_CELLS:
                c = cells[k]
                lo, hi = np.asarray(c.lo[:2], float), np.asarray(c.hi[:2], float)
                cells_x[r] = [1.0, *rel((lo + hi) / 2),
                              *np.minimum((hi - lo) / 2 / SCALE, _CLIP), float(0 in c.candidates)]
                context.cell_nodes[r] = sorted(node_class[j] for j in c.candidates
                                               if j in node_class)
                context.cell_goal[r] = 0 in c.candidates
        for j, r in node_rank.items():
            if 0 <= r < K_NODES:
                nodes_x[r] = [1.0, *rel(ctg.nodes[j]), float(ctg.cost[j]) / SCALE]
        goal_seen = float(0 in node_rank)
    x = np.concatenate([head, [goal_seen], boxes.ravel(), cells_x.ravel(), nodes_x.ravel()])
    return x.astype(np.float32), context


class StrategyNet(nn.Module):
    """An MLP from the features to every head's logits (one output layer, split per head)."""

    def __init__(self, n_in: int, sizes: Sequence[int], hidden: Sequence[int] = (256, 256)
                 ) -> None:
        super().__init__()
        self.trunk, width = relu_trunk(n_in, hidden)
        self.out = nn.Linear(width, int(sum(sizes)))
        self.n_in = int(n_in)
        self.sizes = [int(s) for s in sizes]
        self.hidden = [int(h) for h in hidden]

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        return list(torch.split(self.out(self.trunk(x)), self.sizes, dim=-1))


def k_best(log_probs: Sequence[np.ndarray], k: int, per_head: int | Sequence[int] = 3,
           floor: float = 12.0) -> list[tuple[int, ...]]:
    """The ``k`` most probable combinations of one class per independent head, best first,
    among each head's ``per_head`` likeliest classes (one number, or one per head) that are
    within ``floor`` of its best in log-probability (best-first search; each combination is
    reached once, by raising heads in non-decreasing order)."""
    widths = [per_head] * len(log_probs) if isinstance(per_head, int) else list(per_head)
    # (a head of width 1 keeps its best class, the first of ties as the stable sort has it)
    order = [np.argsort(-lp, kind="stable")[:w] if w > 1 else np.array([int(np.argmax(lp))])
             for lp, w in zip(log_probs, widths)]
    ranked = [lp[o] for lp, o in zip(log_probs, order)]
    ranked = [r[r >= r[0] - floor] if len(r) > 1 else r for r in ranked]
    live = [h for h, r in enumerate(ranked) if len(r) > 1]
    start = tuple(0 for _ in live)
    heap = [(0.0, start, 0)]
    out: list[tuple[int, ...]] = []
    best = [int(o[0]) for o in order]
    while heap and len(out) < k:
        neg, idx, last = heapq.heappop(heap)
        combo = list(best)
        for h, i in zip(live, idx):
            combo[h] = int(order[h][i])
        out.append(tuple(combo))
        for p in range(last, len(idx)):
            r = ranked[live[p]]
            if idx[p] + 1 < len(r):
                nxt = idx[:p] + (idx[p] + 1,) + idx[p + 1:]
                heapq.heappush(heap, (neg + float(r[idx[p]] - r[idx[p] + 1]), nxt, p))
    return out


def _terminal_options(log_probs: Sequence[np.ndarray], context: Context
                      ) -> tuple[list[tuple[int, int, int, int, int]], np.ndarray]:
    """The terminal's possible ``(arrival, band, cell, node, reach)`` classes at a state and
    the log-probability of each: an arrival step the model has (nothing else chosen), or a
    cell, a node it sees, a reach count exactly where it sees the goal, and a band."""
    arrival, band, cell, node, reach = log_probs
    options: list[tuple[int, int, int, int, int]] = []
    scores: list[float] = []
    for a in context.arrival:
        if a < len(arrival):
            options.append((a, 0, 0, 0, 0))
            scores.append(arrival[a] + band[0] + cell[0] + node[0] + reach[0])
    for c, nodes in enumerate(context.cell_nodes):
        counts = range(1, len(reach)) if context.cell_goal[c] else (0,)
        for n in nodes:
            for r in counts:
                base = arrival[0] + cell[1 + c] + node[n] + reach[r]
                for b in range(1, len(band)):
                    options.append((0, b, 1 + c, n, r))
                    scores.append(base + band[b])
    return options, np.asarray(scores, dtype=float)


BUMP = True
"""Default of :attr:`StrategyPlanner.bump`."""

WORLDS = 4
"""World models a planner keeps (the oldest goes first)."""


def bump(key: Sequence[str]) -> tuple[str, ...] | None:
    """``key`` with its cost-to-go reach count ``t`` as ``t + 1`` (one step more from the
    horizon's end to the goal); None where it has none or the last (:data:`REACH_STEPS` ``+
    1``: farther). Where ``t`` steps cannot hold, ``t + 1`` is the key's next try: on the
    expert's own states of 60 validation streets the top candidate's LP failed on 135 of 862,
    and its reach count one step short was why on 34 of them."""
    prefix = "ctg_reach_t"
    out, bumped = [], False
    for item in key:
        if item.startswith(prefix) and int(item[len(prefix):]) <= REACH_STEPS:
            item, bumped = f"{prefix}{int(item[len(prefix):]) + 1}", True
        out.append(item)
    return tuple(sorted(out)) if bumped else None


class StrategyPlanner:
    """The policy: rank strategies, fly the first whose LP certifies a plan, else the MILP
    (which also decides after :data:`STALL_LIMIT` decisions in a row without progress).

    After each ``act``: ``fell_back`` / ``by_expert`` (the MILP decided), ``repaired`` (a
    candidate's smaller MILP decided, :data:`REPAIRS`), ``last_rank`` (the candidate flown, 0
    the top one; the number of candidates after a repair, None after a fallback); ``stats``
    counts decisions, fallbacks, repairs, LP and repair solves and the ranks flown over the
    planner's life."""

    name = "strategy"

    def __init__(self, net: StrategyNet, heads: Heads, mean: np.ndarray, std: np.ndarray,
                 config: PlannerConfig, top_k: int = TOP_K, vehicle: Vehicle | None = None,
                 meta: dict[str, Any] | None = None, path: str | None = None,
                 repairs: int = REPAIRS) -> None:
        if not (isinstance(top_k, int) and top_k >= 1):
            raise ValueError(f"top_k must be an integer >= 1, got {top_k!r}")
        if not (isinstance(repairs, int) and 0 <= repairs <= top_k):
            raise ValueError(f"repairs must be an integer in [0, top_k = {top_k}], got "
                             f"{repairs!r}")
        self.net, self.heads = net.eval(), heads
        self.mean, self.std = np.asarray(mean, np.float32), np.asarray(std, np.float32)
        self.config, self.top_k, self.meta, self.path = config, top_k, dict(meta or {}), path
        self.repairs = repairs
        self._expert = (MILPExpert(vehicle, config, keep_models=True) if vehicle is not None
                        else None)
        self.fell_back = self.by_expert = self.repaired = False
        self.last_rank: int | None = None
        self.stats: Counter[str] = Counter()
        self._last: tuple[tuple[str, ...], Formulation] | None = None
        """The key flown last and its state's model: shifted a step, the second candidate."""
        self._context: Context | None = None
        self._shifted: tuple[str, ...] | None = None
        self._last_objective: float | None = None
        self._stalled = 0
        """Consecutive LP decisions without progress since the MILP last decided
        (:data:`STALL_LIMIT`)."""
        self.face_width = 1
        """Classes of each face head the candidates vary over (1: the likeliest only, so the
        candidates differ in the terminal's choices and the maneuvers, which decide whether
        an LP is feasible; a face nothing presses on is the LP's own choice anyway)."""
        self.bump = BUMP
        """After a candidate whose LP cannot hold, try it next with one step more to the goal
        (:func:`bump`) in the place of the last candidate; its plan is flown only if it is not
        a costly one (:meth:`_costly`: a bumped plan that loses the last plan's progress
        leaves the decision to the next candidates, the repairs and the MILP, which found the
        18 m/s reversal's split-S where the bumped plan braked, 3 s slower)."""
        self.parametric = True
        """Solve the candidates' LPs on the world's model built once
        (:class:`ltima.experts.parametric.WorldLP`: the same plans as
        :func:`~ltima.experts.binaries.solve_key`, from bounds); False: a model per LP."""
        self._worlds: dict[int, tuple[World, WorldLP]] = {}
        trunk = [linear_weights(m) for m in net.trunk if isinstance(m, nn.Linear)]
        self._weights = tuple(w for w, _ in trunk)
        self._biases = tuple(b for _, b in trunk)
        self._buffers = tuple(np.empty(b.size, np.float32) for b in self._biases)
        self._out = linear_weights(net.out)
        self._logits = np.empty(self._out[1].size, np.float32)
        self._splits = np.cumsum(net.sizes)[:-1]
        self._starts = np.concatenate([[0], self._splits]).astype(np.intp)
        self._counts = np.asarray(net.sizes, dtype=np.intp)

    def log_probs(self, x: np.ndarray) -> list[np.ndarray]:
        """Every head's log-probabilities at the features ``x`` (the compiled forward pass,
        :func:`ltima.training.policies.inference.dense`)."""
        h = ((x - self.mean) / self.std).astype(np.float32)
        if self._weights:
            forward(h, self._weights, self._biases, self._buffers)
            h = self._buffers[-1]
        dense(h, *self._out, self._logits, False)
        z = self._logits.astype(np.float64)  # every head's log-softmax at once, per segment
        z -= np.repeat(np.maximum.reduceat(z, self._starts), self._counts)
        z -= np.repeat(np.log(np.add.reduceat(np.exp(z), self._starts)), self._counts)
        return np.split(z, self._splits)

    def reset(self) -> None:
        self._last, self._last_objective, self._stalled = None, None, 0
        if self._expert is not None:
            self._expert.reset()

    def candidates(self, vehicle: Vehicle, world: World, state: np.ndarray,
                   previous_velocity: np.ndarray, k: int | None = None) -> list[tuple[str, ...]]:
        """The ``k`` (default ``top_k``) most probable keys at this state: the terminal's
        choices (arrival step, or band, cell, node and reach count) as one factor over the
        combinations the state's :class:`Context` allows, the other heads independent."""
        x, context = strategy_inputs(vehicle, world, state, previous_velocity, self.config)
        log_probs = self.log_probs(x)
        k = k or self.top_k
        names = self.heads.names
        terminal = [self.heads.index[n] for n in ("arrival", "band", "cell", "node", "reach")]
        options, scores = _terminal_options([log_probs[h] for h in terminal], context)
        rest = [h for h in range(len(names)) if h not in terminal]
        if not options:  # (no cell in reach: the model cannot be built; the MILP decides)
            return []
        factors = [scores] + [log_probs[h] for h in rest]
        keys: list[tuple[str, ...]] = []
        widths = [len(scores)] + [self.face_width if names[h].startswith(("face", "safe")) else 3 for h in rest]
        for combo in k_best(factors, 4 * k, widths):
            classes = [0] * len(names)
            for h, c in zip(terminal, options[combo[0]]):
                classes[h] = c
            for h, c in zip(rest, combo[1:]):
                classes[h] = c
            key = self.heads.decode(classes)
            if key not in keys:
                keys.append(key)
                if len(keys) == k:
                    break
        if self._last is not None and context.model is not None and keys:
            shifted = shift_key(self._last[0], self._last[1], context.model)
            if not any(item.startswith("r_") for item in shifted):
                shifted += tuple(item for item in keys[0] if item.startswith((*TERMINAL_ITEMS, "safe_face_")))
            shifted = tuple(sorted(shifted))
            self._shifted = shifted
            if shifted not in keys:
                keys.insert(min(1, len(keys)), shifted)
                keys = keys[:k]
        self._context = context
        return keys

    def act(self, observation: np.ndarray | None, env: LTIMAEnv) -> dict[str, Any]:
        env = unwrapped(env)
        vehicle, world = env.vehicle, env.world
        state, prev = env.state.copy(), env.previous_velocity.copy()
        self.stats["decisions"] += 1
        self._context, self._shifted = None, None  # (candidates sets them)
        keys = self.candidates(vehicle, world, state, prev)
        chosen = None
        tried, bumped = list(keys), set()
        rank = 0
        while rank < len(tried):
            key = tried[rank]
            self.stats["lp_solves"] += 1
            plan = self._solve(vehicle, world, state, prev, key)
            if plan.ok and not (key in bumped and self._costly(vehicle, rank, plan)):
                chosen = (rank, key, plan)
                break
            later = bump(key) if self.bump and not plan.ok else None
            if later is not None and later not in tried:  # next, in the place of the last
                tried.insert(rank + 1, later)
                del tried[len(keys):]
                bumped.add(later)
                self.stats["bumps"] += 1
            rank += 1
        repaired = False
        if chosen is None:  # the smaller MILPs of the first candidates, before the full one
            found = self.repair(vehicle, world, state, prev, keys)
        elif self._costly(vehicle, chosen[0], chosen[2]):  # the ranking chose a costly way
            self.stats["quality_checks"] += 1
            cost = chosen[2].objective
            found = self.repair(vehicle, world, state, prev, keys,
                                 math.inf if cost is None else cost)
        else:
            found = None
        if found is not None:
            chosen, repaired = (len(keys), *found), True
        shifted = self._shifted
        if (chosen is not None and self._no_progress(chosen[2]) and shifted is not None
                and shifted not in tried[:chosen[0] + 1]):
            self.stats["lp_solves"] += 1
            alt = solve_key(vehicle, world, state, prev, self.config, shifted,
                            round_terminal=True)
            if alt.ok and alt.objective < chosen[2].objective - 1e-9:
                chosen = (tried.index(shifted) if shifted in tried else len(keys), shifted, alt)
                self.stats["progress_repairs"] += 1
                repaired = False
        if chosen is not None:
            self._stalled = self._stalled + 1 if self._no_progress(chosen[2]) else 0
            if self._stalled >= STALL_LIMIT:  # (the MILP's decision below resets the count)
                chosen = None
                self.stats["stall_fallbacks"] += 1
        model = None if self._context is None else self._context.model
        if chosen is not None:
            rank, key, plan = chosen
            self.fell_back = self.by_expert = False
            self.repaired, self.last_rank = repaired, rank
            self.stats["repairs" if repaired else f"rank{rank}"] += 1
            self._last = None if model is None else (key, model)
            self._last_objective = plan.objective
            return plan.action(0, vehicle.planar)
        self.fell_back = self.by_expert = True
        self.repaired, self.last_rank = False, None
        self.stats["fallbacks"] += 1
        self._stalled = 0  # (the MILP's decision starts the count again, whatever the cause)
        if self._expert is None or self._expert.vehicle is not vehicle:
            self._expert = MILPExpert(vehicle, self.config, keep_models=True)
        self._expert.reset()  # its last plan is not what was flown since
        decision = self._expert.decide(state, prev, world)
        self._last, self._last_objective = None, None
        if decision.fallback is None and decision.model is not None and model is not None:
            self._last = (strategy_key(decision.model), model)  # shifted next: the MILP's plan
            self._last_objective = decision.plan.objective
        return decision.action

    def _solve(self, vehicle: Vehicle, world: World, state: np.ndarray, prev: np.ndarray,
               key: tuple[str, ...]) -> Plan:
        """The LP ``key`` leaves at this state: on the world's model where it holds the state
        (built at the world's first LP; :data:`WORLDS` kept), else on a model of its own."""
        model = None if self._context is None else self._context.model
        if not self.parametric or model is None or not vehicle.planar:
            return solve_key(vehicle, world, state, prev, self.config, key)
        held = self._worlds.get(id(world))
        if held is None or held[0] is not world or held[1].vehicle is not vehicle \
                or not held[1].holds(state):
            try:
                held = (world, WorldLP(vehicle, world, self.config, state))
            except Infeasible:  # (a row on the world's constants cannot hold)
                return solve_key(vehicle, world, state, prev, self.config, key)
            self._worlds[id(world)] = held
            self.stats["world_models"] += 1
            while len(self._worlds) > WORLDS:
                self._worlds.pop(next(iter(self._worlds)))
        return held[1].solve(state, prev, key, model)

    def repair(self, vehicle: Vehicle, world: World, state: np.ndarray, prev: np.ndarray,
                keys: Sequence[tuple[str, ...]], than: float = math.inf
                ) -> tuple[tuple[str, ...], Plan] | None:
        """The first of the first :attr:`repairs` candidates ``keys`` whose smaller MILP
        (:func:`~ltima.experts.binaries.solve_partial`) certifies a plan cheaper than ``than``,
        with that plan; None if none does (what :meth:`act` does before the full MILP, and
        with a costly plan)."""
        for key in keys[:self.repairs]:
            self.stats["repair_solves"] += 1
            plan = solve_partial(vehicle, world, state, prev, self.config, key)
            if plan.ok and plan.objective is not None and plan.objective < than - 1e-6:
                return key, plan
        return None

    def _costly(self, vehicle: Vehicle, rank: int, plan: Plan) -> bool:
        """Whether a certified plan is checked against the smaller MILPs
        (:data:`QUALITY_SLACK`): it costs more than the last plan flown less a step, by more
        than the slack, or (no plan flown yet) it is not the top candidate's."""
        if self._last_objective is None:
            return rank > 0
        return (plan.objective is not None
                and plan.objective > self._last_objective - vehicle.dt + QUALITY_SLACK)

    def _no_progress(self, plan: Plan) -> bool:
        """Whether ``plan`` costs no less than the last plan flown, less :data:`PROGRESS`: a
        plan that does not bring the arrival nearer (a stall) is checked against the last
        plan's continuation."""
        return (self._last_objective is not None and plan.objective is not None
                and plan.objective > self._last_objective - PROGRESS)


def save_strategy(path: str | Path, net: StrategyNet, heads: Heads, mean: np.ndarray,
                  std: np.ndarray, config: PlannerConfig, meta: dict[str, Any]) -> Path:
    """Write a strategy checkpoint (``torch.save`` of a dict, :data:`CHECKPOINT_FORMAT`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"format": CHECKPOINT_FORMAT, "state_dict": net.state_dict(),
                "net": {"n_in": net.n_in, "sizes": net.sizes,
                        "hidden": net.hidden},
                "heads": asdict(heads), "mean": torch.as_tensor(np.asarray(mean, np.float32)),
                "std": torch.as_tensor(np.asarray(std, np.float32)),
                "config": json.loads(json.dumps(asdict(config))),
                "meta": json.loads(json.dumps(meta)),
                "saved": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}, path)
    return path


def _read(path: str | Path) -> dict[str, Any]:
    try:  # (tensors and plain data only: no pickled code runs)
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise ValueError(f"{path} is not a readable checkpoint ({type(err).__name__}: "
                         f"{err})") from None
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a strategy checkpoint ({CHECKPOINT_FORMAT}): train "
                         f"one with ltima train strategy")
    missing = [k for k in _KEYS if k not in data]
    if missing:
        raise ValueError(f"strategy checkpoint {path} lacks {missing}: it was not written by "
                         f"save_strategy")
    return data


_KEYS = ("state_dict", "net", "heads", "mean", "std", "config")


def is_strategy_checkpoint(path: str | Path) -> bool:
    """Whether the ``.pt`` file at ``path`` holds a strategy predictor."""
    try:
        _read(path)
    except ValueError:
        return False
    return True


def load_strategy(path: str | Path, top_k: int | None = None,
                  vehicle: Vehicle | None = None, repairs: int | None = None) -> StrategyPlanner:
    """The planner of the strategy checkpoint at ``path`` (a clear error for anything else),
    trying ``top_k`` candidates (default: the checkpoint's) and the smaller MILPs of the first
    ``repairs`` (default :data:`REPAIRS`, at most ``top_k``) before the full MILP."""
    data = _read(path)
    meta = data.get("meta") or {}
    top_k = int(meta.get("top_k", TOP_K)) if top_k is None else top_k
    try:
        net = StrategyNet(**data["net"])
        net.load_state_dict(data["state_dict"])
    except (TypeError, RuntimeError) as err:
        raise ValueError(f"strategy checkpoint {path}: its weights do not fit its net "
                         f"({type(err).__name__}: {str(err).splitlines()[0]})") from None
    fields_h = dict(data["heads"])
    if "reach_steps" not in fields_h and len(net.sizes) > 2:
        # trained before the heads recorded it (the expert then counted 6): the reach head's
        # own size says; a count it cannot name is never proposed, and every candidate is
        # checked by its LP anyway
        fields_h["reach_steps"] = int(net.sizes[2]) - 3
    heads = Heads(**fields_h)
    if net.sizes != [n for _, n in heads.sizes()]:
        raise ValueError(f"strategy checkpoint {path}: its net's outputs do not fit its heads")
    cfg = dict(data["config"])
    fields: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items()}
    config = PlannerConfig(**fields)
    repairs = min(REPAIRS, top_k) if repairs is None else repairs
    return StrategyPlanner(net, heads, data["mean"].numpy(), data["std"].numpy(), config, top_k,
                           vehicle, meta, str(path), repairs)
