"""The integer part of one receding-horizon solve, its *strategy* (Bertsimas and Stellato's
term), and the LP that is left once it is fixed.

A solved model's strategy is the value of every integer variable: per step the mode or
maneuver and the speed-sector code, per obstacle-step the face the step keeps beyond (LTI
segments, ``f_{i}_{k}_{j}``; maneuver samples, ``g_{i}_{j}_{k}_{h}``), the safe terminal's band
and faces, the cost-to-go's cell and node and its reach count, eq. (16)'s arrival step.

- :func:`strategy_of` reads it from a solved model.
- :func:`complete` adds the rows of every reachable obstacle-step that lazy constraint
  generation left out and gives their face binaries the values the solution satisfies, so the
  strategy speaks for the model with *every* row: fixing it keeps every row, the safe terminal
  included, and the MILP's safety argument carries over to the LP.
- :func:`fix` fixes every integer variable at its value (a binary the strategy does not name is
  an error: nothing is left to the solver), and :func:`solve_fixed` solves the LP that is left.
- :func:`canonical` names a strategy without the world's indices (boxes, cells and nodes by
  their distance rank), so that one learned from one street applies to another;
  :func:`solve_key` solves the LP such a key leaves at any state (:class:`KeyValues`), and
  :func:`solve_partial` the smaller MILP it leaves with some families of binaries free.
"""

from __future__ import annotations

import dataclasses
import re
import time
from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pulp

from ltima.experts.milp import FREE, Formulation
from ltima.experts.rows import Infeasible, expr_value, row_slack
from ltima.experts.strategies import (
    Plan,
    PlannerConfig,
    receding_horizon_model,
    solve_formulation,
)
from ltima_gym.vehicle import Vehicle
from ltima_gym.world import World

__all__ = ["strategy_of", "complete", "fix", "solve_fixed", "canonical", "decode",
           "KeyValues", "solve_key", "solve_partial", "PARTIAL_FREE", "strategy_key", "terminal_ranks", "TERMINAL",
           "TERMINAL_ITEMS", "shift_key",
           "FEASIBILITY_TOL"]

FEASIBILITY_TOL = 1e-6
"""A row holds at the solution if it is violated by no more than this (HiGHS's own primal
feasibility tolerance is 1e-7)."""


def strategy_of(f: Formulation) -> dict[str, int]:
    """Every integer variable of the solved model ``f`` at its (rounded) value."""
    out = {}
    for v in f.prob.variables():
        if v.cat == pulp.LpInteger:
            if v.varValue is None:
                raise ValueError(f"{v.name} has no value: solve the model first")
            out[v.name] = int(round(v.varValue))
    return out


def complete(f: Formulation, tol: float = FEASIBILITY_TOL) -> int:
    """Add the rows of every reachable obstacle-step ``f`` (solved) does not hold yet and set
    their face binaries to a face the solution keeps beyond (the one with the most slack); the
    other new binaries are 0 where their one-face row asks for none. Returns how many
    obstacle-steps were added; raises ``ValueError`` if the solution breaks one of them."""
    before_rows = {c.name for c in f.prob.constraints()}
    before_vars = {v.name for v in f.prob.variables()}
    added = f.constrain_all()
    new_rows = {c.name: c for c in f.prob.constraints() if c.name not in before_rows}
    rows_of: dict[str, list[pulp.LpConstraint]] = defaultdict(list)
    for c in new_rows.values():
        for v in c:
            rows_of[v.name].append(c)
    for name, c in new_rows.items():
        if c.sense != pulp.LpConstraintEQ or "_one_face" not in name:
            continue
        sel = [v for v in c if v.name not in before_vars]
        rest = sum(a * (v.varValue or 0.0) for v, a in c.items() if v.name in before_vars)
        need = -(c.constant + rest)  # sum(sel) = need, 0 or 1
        for v in sel:
            v.varValue = 0.0
        if need < 0.5:
            continue
        best, best_slack = None, -np.inf
        for v in sel:
            v.varValue = 1.0
            slack = min(row_slack(r) for r in rows_of[v.name])
            v.varValue = 0.0
            if slack > best_slack:
                best, best_slack = v, slack
        if best is None or best_slack < -tol:
            raise ValueError(f"{name}: the solution keeps beyond no face of that box (slack "
                             f"{best_slack:.3g})")
        best.varValue = 1.0
    return added


def fix(f: Formulation, strategy: Mapping[str, int]) -> None:
    """Fix every integer variable of ``f`` at ``strategy``'s value: what is left is an LP."""
    missing = [v.name for v in f.prob.variables()
               if v.cat == pulp.LpInteger and v.name not in strategy]
    if missing:
        raise ValueError(f"the strategy leaves {len(missing)} binaries free, e.g. "
                         f"{missing[0]!r}: complete it first")
    for v in f.prob.variables():
        if v.cat == pulp.LpInteger:
            value = float(strategy[v.name])
            v.lowBound = v.upBound = value
            v.cat = pulp.LpContinuous


def solve_fixed(f: Formulation, strategy: Mapping[str, int], config: PlannerConfig,
                name: str = "fixed_strategy") -> Plan:
    """The LP left once ``strategy`` is fixed in ``f`` (built, unsolved, with every reachable
    obstacle-step's rows: ``obstacle_rows="reachable"``), solved: ``plan.ok`` says whether the
    strategy is feasible at this state, ``plan.objective`` what it costs."""
    if f.obstacle_rows == "lazy":
        raise ValueError("a fixed strategy needs every reachable obstacle-step's rows: build "
                         "the model with obstacle_rows='reachable'")
    fix(f, strategy)
    return solve_formulation(f, name, config, time.perf_counter(), node_limit=None)


# -- a strategy without the world's indices ---------------------------------------------------
_FACE = re.compile(r"f_(\d+)_(\d+)_(\d+)|g_(\d+)_(\d+)_(\d+)_(\d+)|safe_face_k(\d+)_f(\d+)")
_KEY = re.compile(r"(f_\d+_|g_\d+_\d+_|safe_face_)s(\d+)(_f?\d+)|ctg_(cell|node)_r(-?\d+)")
"""An item of a :func:`canonical` key that names a box (its prefix, rank and face) or the
terminal's cell or node (by rank)."""
_ROWS = {"f": "eq36_avoid_i{0}_k{1}_f{2}_", "g": "eq38_avoid_i{0}_j{1}_k{2}_f{3}_",
         "safe_face": "safe_avoid_k{0}_f{1}_"}


def _rank(points: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Rank of each point by distance from ``origin`` (nearest 0; ties by index)."""
    d = np.linalg.norm(np.asarray(points, float) - origin, axis=1)
    ranks = np.empty(len(d), dtype=int)
    ranks[np.lexsort((np.arange(len(d)), d))] = np.arange(len(d))
    return ranks


def terminal_ranks(f: Formulation, cells: Sequence[Any] | None = None,
                   nodes: Sequence[int] | None = None) -> tuple[dict[int, int], dict[int, int]]:
    """Cell position -> rank and node id -> rank, by distance from ``p_0`` (the goal node
    ranks as itself, -1), over the terminal's cells and nodes (``f``'s own where not given:
    :func:`ltima.experts.terminal.terminal_choices`)."""
    from ltima.experts.cost_to_go import cost_to_go

    cells = f.terminal_cells if cells is None else cells
    nodes = f.terminal_nodes if nodes is None else nodes
    p0 = f.x_init[:2]
    centres = np.array([[(c.lo[0] + c.hi[0]) / 2, (c.lo[1] + c.hi[1]) / 2]
                        for c in cells]).reshape(-1, 2)
    cell_rank = dict(enumerate(_rank(centres, p0).tolist()))
    others = [j for j in nodes if j != 0]
    node_rank = dict(zip(others, _rank(cost_to_go(f.world).nodes[others].reshape(-1, 2),
                                       p0).tolist()))
    if 0 in nodes:
        node_rank[0] = -1
    return cell_rank, node_rank


def canonical(f: Formulation, strategy: Mapping[str, int], tight_only: bool = True,
              tol: float = FEASIBILITY_TOL) -> tuple[str, ...]:
    """The strategy's ones without the world's indices, sorted: boxes by their distance rank
    (``f_{i}_s{rank}_{j}``, ``g_{i}_{j}_s{rank}_{h}``, ``safe_face_s{rank}_f{h}``), the
    terminal's cell and node by theirs (``ctg_cell_r{rank}``, ``ctg_node_r{rank}``, the goal
    ``r-1``). ``tight_only`` keeps a face only where one of its rows is tight at the solution
    ``f`` holds (CoCo's merge of strategies that differ in faces nothing presses on)."""
    boxes = f.box_ranks()
    cells, nodes = terminal_ranks(f)
    tight = {c.name for c in f.prob.constraints()
             if tight_only and c.name.startswith(("eq36_avoid", "eq38_avoid", "safe_avoid"))
             and abs(row_slack(c)) <= tol}
    out = []
    for name, value in strategy.items():
        if value != 1:
            continue
        m = _FACE.fullmatch(name)
        if m and m.group(1) is not None:
            i, k, j = m.group(1, 2, 3)
            key, prefix = f"f_{i}_s{boxes[int(k)]}_{j}", _ROWS["f"].format(i, k, j)
        elif m and m.group(4) is not None:
            i, jj, k, h = m.group(4, 5, 6, 7)
            key, prefix = f"g_{i}_{jj}_s{boxes[int(k)]}_{h}", _ROWS["g"].format(i, jj, k, h)
        elif m:
            k, h = m.group(8, 9)
            key, prefix = f"safe_face_s{boxes[int(k)]}_f{h}", _ROWS["safe_face"].format(k, h)
        elif name.startswith("ctg_cell_k"):
            out.append(f"ctg_cell_r{cells[int(name[10:])]}")
            continue
        elif name.startswith("ctg_node_j"):
            out.append(f"ctg_node_r{nodes[int(name[10:])]}")
            continue
        else:
            out.append(name)
            continue
        if not tight_only or any(t.startswith(prefix) for t in tight):
            out.append(key)
    return tuple(sorted(out))


def strategy_key(f: Formulation) -> tuple[str, ...]:
    """The merged :func:`canonical` key of the solved model ``f`` (completed first: the rows
    lazy generation left out are added to ``f``)."""
    complete(f)
    return canonical(f, strategy_of(f))


def decode(key: Sequence[str], f: Formulation) -> dict[str, int]:
    """A strategy for the model ``f`` (built, unsolved, every reachable obstacle-step's rows)
    from a :func:`canonical` key, perhaps of another state or world: its ones mapped back to
    this model's boxes, cells and nodes (those it has), every other binary 0, and every face
    the key does not name (a merged one, or a box it did not know) set to the face that looks
    at ``p_0``, wherever the model's one-face rows ask for one."""
    boxes = {r: k for k, r in f.box_ranks().items()}
    cell_rank, node_rank = terminal_ranks(f)
    cells = {r: k for k, r in cell_rank.items()}
    nodes = {r: j for j, r in node_rank.items()}
    out = {v.name: 0 for v in f.prob.variables() if v.cat == pulp.LpInteger}
    for item in key:
        m = _KEY.fullmatch(item)
        name: str | None = item
        if m is not None and m.group(1):  # a face: prefix, box rank, face
            k = boxes.get(int(m.group(2)))
            box = "k" if m.group(1) == "safe_face_" else ""
            name = None if k is None else f"{m.group(1)}{box}{k}{m.group(3)}"
        elif m is not None:  # the terminal's cell or node by rank
            table, letter = (cells, "k") if m.group(4) == "cell" else (nodes, "j")
            hit = table.get(int(m.group(5)))
            name = None if hit is None else f"ctg_{m.group(4)}_{letter}{hit}"
        if name in out:
            out[name] = 1
    _fill_faces(f, out)
    return out


def _fill_faces(f: Formulation, strategy: dict[str, int]) -> None:
    """Set a face wherever a one-face row asks for one and the strategy names none: the face
    of the box (``lo``/``hi`` of an axis) that ``p_0`` lies beyond by the most."""
    geo, p0 = f.world.geometry, f.x_init
    for c in f.prob.constraints():
        if c.sense != pulp.LpConstraintEQ or "_one_face" not in c.name:
            continue
        sel = [v for v in c if v.name.startswith(("f_", "g_", "safe_face_"))]
        names = {v.name for v in sel}
        need = -(c.constant + sum(a * strategy.get(v.name, 0) for v, a in c.items()
                                  if v.name not in names))
        if need < 0.5 or any(strategy[v.name] for v in sel):
            continue
        box = re.search(r"_k(\d+)", c.name)
        assert box is not None  # (every one-face row names its box)
        k = int(box.group(1))
        by_face = {int(re.findall(r"\d+", v.name)[-1]): v for v in sel}  # the face index ends it
        faces = [(a, s) for a in f.axes for s in (-1.0, 1.0)]
        beyond = [s * (p0[a] - (geo.lo[k][a] if s < 0 else geo.hi[k][a])) for a, s in faces]
        strategy[by_face[int(np.argmax(beyond))].name] = 1


# -- the LP a key leaves, at any state ----------------------------------------------------------
_FAMILY = {"f": "eq36", "g": "eq38", "safe_face": "safe"}


class KeyValues:
    """A :func:`canonical` key as :attr:`~ltima.experts.milp.Formulation.fixed`: each binary's
    value in the terms of the model being built (its boxes, cells and nodes by rank).

    The key names the faces something presses on; :meth:`rows` are those obstacle-steps, the
    ones a lazy model starts from. The face of any other obstacle-step (one that lazy
    constraint generation adds because the solution so far breaks it) is the face that solution
    lies farthest beyond, so the LP keeps the plan where it was; every other binary is 1 if the
    key names it, else 0, but for a key that names no mode at step 0 (the learned predictor's:
    it has no mode head), whose mode is the one the environment schedules at the state (the
    slowest whose speed range holds the speed; where two modes hold it, 3 m/s for the X-Cell,
    both were 0 before, and the LP had no step-0 acceleration rows). One instance serves one
    model (it caches the model's ranks)."""

    def __init__(self, key: Sequence[str], relax: Sequence[str] = (),
                 free: Sequence[str] = (), free_unnamed: bool = False) -> None:
        self.key = tuple(key)
        self.relax = tuple(relax)
        """Prefixes of binaries left to the LP, relaxed to ``[0, 1]`` (:func:`solve_key`)."""
        self.free = tuple(free)
        """Prefixes of binaries left to branch and bound (:data:`~ltima.experts.milp.FREE`;
        :func:`solve_partial`)."""
        self.free_unnamed = free_unnamed
        """The faces of an obstacle-step the key names none of are left to branch and bound
        too, not set to the face the solution so far lies farthest beyond."""
        self.faces: dict[tuple[str, int, int, int], int] = {}
        """``(family, step, segment, box rank) -> face``."""
        self.cell: int | None = None
        self.node: int | None = None
        self.literal: set[str] = set()
        for item in self.key:
            m = _KEY.fullmatch(item)
            if m is None:
                self.literal.add(item)
            elif m.group(1):
                prefix = m.group(1)[:-1]
                idx = [int(x) for x in re.findall(r"\d+", prefix)]
                step, seg = (idx + [-1, -1])[:2]
                self.faces[(_FAMILY[prefix.rstrip("_0123456789")], step, seg,
                            int(m.group(2)))] = int(re.findall(r"\d+", m.group(3))[0])
            elif m.group(4) == "cell":
                self.cell = int(m.group(5))
            else:
                self.node = int(m.group(5))
        self._names_mode = any(item.startswith("b_0_") for item in self.literal)
        self._model: Formulation | None = None
        self._ranks: dict[int, int] = {}
        self._terminal: tuple[dict[int, int], dict[int, int]] | None = None
        self._chosen: dict[tuple[str, int, int, int], int] = {}

    def _bind(self, f: Formulation) -> None:
        if self._model is not f:
            self._model, self._ranks, self._terminal = f, f.box_ranks(), None
            self._chosen.clear()

    def rows(self, f: Formulation) -> set[tuple[str, int, int]]:
        """The obstacle-steps ``(family, box, step)`` the key names a face of, in ``f``'s
        boxes (a rank ``f`` does not have is left out)."""
        self._bind(f)
        box = {r: k for k, r in self._ranks.items()}
        return {(family, box[rank], f.horizon if family == "safe" else step)
                for family, step, _, rank in self.faces if rank in box}

    def __call__(self, f: Formulation, name: str) -> int | str | None:
        self._bind(f)
        if self.relax and name.startswith(self.relax):
            return None
        if self.free and name.startswith(self.free):
            return FREE
        m = _FACE.fullmatch(name)
        if m is None:
            if name.startswith("b_0_") and not self._names_mode:
                # a key that names no mode at step 0 (the predictor's never do): the mode the
                # environment schedules at this state, whose envelope step 0 is flown in
                return int(int(name[4:]) == f.vehicle.mode_of(f.x_init))
            if name.startswith(("ctg_cell_k", "ctg_node_j")):
                if self._terminal is None:
                    self._terminal = terminal_ranks(f)
                cells, nodes = self._terminal
                if name.startswith("ctg_cell_k"):
                    return int(cells[int(name[10:])] == self.cell)
                return int(nodes[int(name[10:])] == self.node)
            return int(name in self.literal)
        if m.group(1) is not None:
            family, (i, k, face), seg = "eq36", map(int, m.group(1, 2, 3)), -1
        elif m.group(4) is not None:
            i, seg, k, face = map(int, m.group(4, 5, 6, 7))
            family = "eq38"
        else:
            family, i, seg, (k, face) = "safe", -1, -1, map(int, m.group(8, 9))
        step = (family, i, seg, self._ranks[k])
        if step in self.faces:
            return int(self.faces[step] == face)
        if self.free_unnamed:
            return FREE
        if step not in self._chosen:
            self._chosen[step] = self._farthest_face(f, family, k, i, seg)
        return int(self._chosen[step] == face)

    @staticmethod
    def _farthest_face(f: Formulation, family: str, k: int, i: int, seg: int) -> int:
        """The face the current solution's segment lies farthest beyond (-1: none asked for),
        among those its known end ``p_0`` lies beyond (an LTI step from the current state)."""
        slacks = f.face_slacks(family, k, f.horizon if family == "safe" else i)
        if not len(slacks):
            return -1
        ends = slacks[max(seg, 0)]
        score = ends.min(axis=0)
        if family == "eq36" and i == 0:
            score = np.where(ends[0] >= -FEASIBILITY_TOL, score, -np.inf)
        return int(np.argmax(score))


def shift_key(key: Sequence[str], before: Formulation, after: Formulation) -> tuple[str, ...]:
    """A key of the state of ``before`` one step on, in the ranks of ``after`` (any models,
    built or not, of the two states): its faces, maneuvers and arrival step move a step
    earlier (those of step 0 are gone), the safe terminal's faces and the terminal's choices
    are dropped (the new horizon's end is elsewhere), boxes are named by their new ranks
    (one ``after`` cannot meet is dropped)."""
    box = {r: k for k, r in before.box_ranks().items()}
    rank = after.box_ranks()
    out = []
    for item in key:
        m = _KEY.fullmatch(item)
        nums = [int(x) for x in re.findall(r"\d+", item)]
        if item.startswith("r_") and nums[0] > 1:
            out.append(f"r_{nums[0] - 1}")
        elif item.startswith("d_") and nums[0] >= 1:
            out.append(f"d_{nums[0] - 1}_{nums[1]}")
        elif m is not None and m.group(1) and m.group(1)[0] in "fg":
            i, k = nums[0], box.get(int(m.group(2)))
            if i < 1 or k is None or k not in rank:
                continue
            head = f"f_{i - 1}_" if m.group(1)[0] == "f" else f"g_{i - 1}_{nums[1]}_"
            out.append(f"{head}s{rank[k]}{m.group(3)}")
    return tuple(sorted(out))


TERMINAL = ("ctg_cell_", "ctg_node_", "ctg_reach_", "safe_band_")
"""The terminal's choices (cost-to-go cell, node and reach count, the safe terminal's speed
band): what :func:`solve_key` can leave to the LP and round."""
TERMINAL_ITEMS = ("ctg_cell_r", "ctg_node_r", "ctg_reach_t", "safe_band_j")
"""The same choices as items of a :func:`canonical` key."""


def solve_key(vehicle: Vehicle, world: World, state: np.ndarray, previous_velocity: np.ndarray,
              config: PlannerConfig, key: Sequence[str], round_terminal: bool = False) -> Plan:
    """The LP a :func:`canonical` key leaves at this state, solved with lazy obstacle rows
    (:class:`KeyValues`): ``plan.ok`` means the LP is optimal and its plan keeps every
    reachable obstacle-step's rows (the certificate the expert's own lazy solves give), so it
    satisfies every row of the receding-horizon MILP, the safe terminal included, with some
    value of its binaries. ``plan.status`` is ``"infeasible"`` where the key's binaries cannot
    hold at this state, ``"no_solution"`` where the lazy rounds ran out.

    ``round_terminal``: the key's :data:`TERMINAL` choices are not used; a first LP leaves
    them relaxed, they are rounded from its plan (the cell ``p_T`` lies in, the likeliest
    node that cell sees, the likeliest reach count, the slowest band that holds ``v_T``) and
    the LP of the rounded key is solved: the plan flown is always that of a key with every
    binary fixed."""
    if round_terminal:
        loose = [item for item in key if not item.startswith(TERMINAL_ITEMS)]
        first = _solve_values(vehicle, world, state, previous_velocity, config,
                              KeyValues(loose, TERMINAL))
        if not first[0].ok or first[1] is None:
            return first[0]
        build, solve, rounds = first[0].build_time, first[0].solve_time, first[0].iterations
        for rounded in _rounded_terminals(first[1]):
            plan = solve_key(vehicle, world, state, previous_velocity, config, loose + rounded)
            build, solve, rounds = (build + plan.build_time, solve + plan.solve_time,
                                    rounds + plan.iterations)
            if plan.ok:
                break
        plan.build_time, plan.solve_time, plan.iterations = build, solve, rounds
        return plan
    return _solve_values(vehicle, world, state, previous_velocity, config, KeyValues(key))[0]


PARTIAL_FREE = (*TERMINAL, "safe_face_", "r_")
"""What :func:`solve_partial` leaves to branch and bound by default: the terminal's choices,
the safe terminal's faces and eq. (16)'s arrival step."""


def solve_partial(vehicle: Vehicle, world: World, state: np.ndarray,
                  previous_velocity: np.ndarray, config: PlannerConfig, key: Sequence[str],
                  free: Sequence[str] = PARTIAL_FREE, unnamed: bool = True) -> Plan:
    """The smaller MILP a :func:`canonical` key leaves at this state: the binaries of the
    prefixes ``free`` (the key's items of those families dropped) and, with ``unnamed``, the
    faces of every obstacle-step the key names no face of are left to branch and bound under
    the config's node budget; the key's maneuvers, modes, sectors and named faces are fixed as
    :func:`solve_key` fixes them (Nair et al. 2020's neural diving: a predicted partial
    assignment, the sub-MIP solved exactly). ``plan.ok`` certifies the plan as
    :func:`solve_key`'s does: every row of the receding-horizon MILP holds with the plan's
    binaries, the safe terminal included."""
    free = tuple(free)
    loose = [item for item in key if not item.startswith(free)]
    return _solve_values(vehicle, world, state, previous_velocity, config,
                         KeyValues(loose, free=free, free_unnamed=unnamed),
                         node_limit=config.node_limit)[0]


def _solve_values(vehicle: Vehicle, world: World, state: np.ndarray,
                  previous_velocity: np.ndarray, config: PlannerConfig, values: KeyValues,
                  node_limit: int | None = None) -> tuple[Plan, Formulation | None]:
    t0 = time.perf_counter()
    lazy = dataclasses.replace(config, obstacle_rows="lazy")
    try:  # (a row on known values, at the build or in a lazy round, cannot hold)
        f, _ = receding_horizon_model(vehicle, world, state, previous_velocity, lazy,
                                      fixed=values)
        return solve_formulation(f, "strategy", lazy, t0, rows=values.rows(f),
                                 node_limit=node_limit), f
    except Infeasible as err:
        return Plan("strategy", "infeasible", None, None, time.perf_counter() - t0, 0.0,
                    config.backend, f"row {err} cannot hold"), None


def _rounded_terminals(f: Formulation) -> list[list[str]]:
    """The terminal's choices rounded from ``f``'s solution (terminal relaxed), as key items:
    one rounding per cell ``p_T`` lies in (on a boundary, several) and braking band (the one
    that holds ``v_T``, then its neighbours), likeliest first."""
    from ltima.experts.terminal import braking_bands

    values = {v.name: v.varValue or 0.0 for v in f.prob.variables()
              if v.name.startswith(TERMINAL)}
    if not values:  # the plan arrives: nothing to choose
        return [[]]
    p_t = np.array([expr_value(f.p[f.horizon][a]) for a in (0, 1)])
    v_t = np.array([expr_value(f.v[f.horizon][a]) for a in (0, 1)])
    cell_rank, node_rank = terminal_ranks(f)
    inside = [k for k, c in enumerate(f.terminal_cells)
              if np.all(p_t >= np.asarray(c.lo[:2]) - 1e-6)
              and np.all(p_t <= np.asarray(c.hi[:2]) + 1e-6)]
    speed = float(np.max(f.normals @ v_t)) if len(v_t) else 0.0
    bands = braking_bands(f.vehicle, f.n_sides)
    band = next((j for j, (top, _) in enumerate(bands) if speed <= top + 1e-6), len(bands) - 1)
    out = []
    for cell in sorted(inside, key=lambda k: -values.get(f"ctg_cell_k{k}", 0.0)):
        items = [f"ctg_cell_r{cell_rank[cell]}"]
        seen = f.terminal_cells[cell].candidates
        node = max((j for j in f.terminal_nodes if j in seen),
                   key=lambda j: values.get(f"ctg_node_j{j}", 0.0))
        items.append(f"ctg_node_r{node_rank[node]}")
        if 0 in seen:
            reach = [n for n in values if n.startswith("ctg_reach_t")]
            if reach:
                items.append(max(reach, key=lambda n: values[n]))
        out.append(items)
    # the band that holds the relaxed v_T first, then its neighbours (fixing the terminal moves
    # v_T: the relaxed plan can sit on a band's edge)
    near = [j for j in (band, band - 1, band + 1) if 0 <= j < len(bands)]
    return [items + [f"safe_band_j{j}"] for j in near for items in (out or [[]])]
