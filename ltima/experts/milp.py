"""The LTI-MA trajectory MILP (paper sections III and IV), one constraint family per function.

Every family reads the same :class:`~ltima_gym.vehicle.Vehicle` and :class:`~ltima_gym.world.World`
that the environment simulates. Constraints are named with their equation and indices
(``eq27_speed_max_i2_l1_n5``) so an LP dump reads next to the paper.

Conventions
-----------
* Steps ``i = 0 .. T-1`` go from state ``x_i`` to ``x_{i+1}``; ``x_0`` is the known current state
  (constants, not variables), ``u_i`` the velocity command of step ``i``.
* ``b[i][l]`` selects mode ``l`` at the start of step ``i`` (eq. 12), ``d[i][m]`` maneuver ``m``
  during step ``i`` (eq. 13). At ``i = 0`` both are fixed by the known state: only the modes the
  environment schedules at that speed, and only maneuvers whose entry conditions hold now.
* Polygons (eq. 27-32, 34) use N sides with normals ``n = (sin 2pi n/N, cos 2pi n/N)``. Upper
  bounds use the polygon *inscribed* in the circle (offset ``R cos(pi/N)``), so every plan
  satisfies the environment's exact circles; the lower bounds of eq. (29) and (34b) are exact
  already (``v.n >= R`` for some n implies ``|v| >= R``).
* Big-M values come from the variable bounds (interval arithmetic on each row), one per row;
  dynamics rows use the one-step reach instead. When all modes share ``(A, B)`` the choice
  between the LTI step and the maneuvers is written as its convex hull (eq. 14), and under the
  ``"disc"`` acceleration model the modes are merged beyond step 0 (no mode binaries there).
* Obstacles: an LTI step is the segment between its end points; both ends must lie beyond the
  same face of an enlarged box (eq. 36 with one binary set per segment), which keeps the whole
  segment out: no corner cutting. Maneuvers are checked segment by segment along their
  sampled path (eq. 37-38), with binaries shared by all maneuvers as in the paper.
* Obstacle rows (eq. 36-38) live in :mod:`ltima.experts.obstacles`, added per obstacle-step ``(k,
i)``
  (``obstacle_rows``: all, only the reachable ones, or lazily by constraint generation); the
  row-building helpers in :mod:`ltima.experts.rows`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pulp

from ltima.experts.obstacles import (
    OBSTACLE_ROWS,
    ObstacleRows,
    beyond_selected_face,
    eq36_obstacles,
    eq37_38_maneuver_paths,
)
from ltima.experts.rows import (
    CONSTANT_ROW_TOL,
    Expr,
    Infeasible,
    expr_bounds,
    expr_value,
    hamming,
    is_constant,
    lin,
    maneuver_maps,
    polygon_normals,
    row_slack,
)
from ltima_gym.vehicle import Vehicle
from ltima_gym.world import World

__all__ = ["Formulation", "Fixed", "FREE", "build_core", "polygon_normals", "OBSTACLE_ROWS", "lin",
           "beyond_selected_face", "eq36_obstacles", "eq37_38_maneuver_paths"]


FREE = "free"
"""What a :data:`Fixed` function returns for a binary it leaves to the solver: a binary of the
model, so that a partly fixed strategy leaves a smaller MILP."""

Fixed = Mapping[str, int] | Callable[["Formulation", str], "int | str | None"]
"""What :attr:`Formulation.fixed` takes: every binary's value by name, or a function of the
model being built and the binary's name (None: the binary is relaxed to a variable in
``[0, 1]``; :data:`FREE`: it stays a binary)."""

ENTRY_MARGIN = 0.05
"""The default expert's :attr:`Formulation.entry_margin`: eq. (34b) and (35) for a maneuver
planned to start at step ``i >= 2`` hold with this share of their band to spare (the entry
speed's floor raised by it times ``v_in tol``, the steady band narrowed by it), so that the plan
one decision later, where the same start is step ``i - 1``, still finds it feasible from the
state flown. Without it a plan rode both rows' boundaries exactly, the flown state missed them
by 1e-7, and every re-plan postponed the maneuver a step (the hard set's 18 m/s reversal). The
paper's formulation and eq. (15)/(16) keep none (paper 5's split-S comes a step later with it:
16 s against 14 s)."""

MAX_HORIZON = 120
"""Most decision steps a formulation takes: twice the suites' longest flight (60 s at 1 s a
step); the model grows linearly with it, and 10,000 steps would need gigabytes."""

@dataclass
class Formulation(ObstacleRows):
    """Variables and constraints of one LTI-MA MILP over ``T`` steps from a known state."""

    vehicle: Vehicle
    world: World
    x_init: np.ndarray
    previous_velocity: np.ndarray
    horizon: int
    n_sides: int = 16
    prune: bool = True
    name: str = "ltima"
    acceleration_model: str = "disc"
    """Acceleration rows for steps ``i >= 1`` (step 0 is always exact): ``"disc"`` keeps the
    direction-free disc of radius ``min(a_fwd, a_lat)`` inside every lens (conservative);
    ``"v0"`` is the paper's eq. (31) with ``|v_i|`` replaced by ``v0``."""
    obstacle_rows: str = "reachable"
    """Which obstacle-steps get rows up front: ``"all"``, ``"reachable"`` or ``"lazy"`` (module
    docstring)."""
    parametric: bool = False
    """Built once for many states (:mod:`ltima.experts.parametric`): ``p_0`` and ``v_0`` are
    columns whose bounds the caller sets per state, positions are bounded by the street's band
    and :attr:`region` only, nothing is pruned by the state (every mode and maneuver at every
    step, every box in reach at every step, eq. 16's arrival at every step), and the step-0
    acceleration rows' right-hand sides, which depend on ``v_0``, are the caller's to set
    (:attr:`step0_rows`). ``x_init`` is then only where the model was made from."""
    region: tuple[float, float, float, float] | None = None
    """``(x0, y0, x1, y1)``: the positions a parametric model holds (its big-M's are valid
    there)."""
    fixed: Fixed | None = None
    """A strategy (:mod:`ltima.experts.binaries`): every binary is its constant instead of a
    variable (modes, maneuvers, sectors, arrival, faces, the terminal's choices), so the rows
    they switch off are never built and what is built is the LP the strategy leaves: a third of
    the rows of the model with binaries (473 against 1,406 on a slalom state, the same optimum).
    A mapping must name every binary (one it does not name is an error); a callable
    ``fixed(f, name)`` gives each binary's value as the model asks for it (a strategy in the
    world's own terms, :class:`ltima.experts.binaries.KeyValues`), or None to relax it."""
    entry_margin: float = 0.0
    """Share of eq. (34b)/(35)'s bands a maneuver planned at step ``i >= 2`` keeps to spare
    (:data:`ENTRY_MARGIN`; 0: the paper's rows)."""

    def __post_init__(self) -> None:
        veh, T, N = self.vehicle, self.horizon, self.n_sides
        if not (isinstance(T, int) and 1 <= T <= MAX_HORIZON):
            raise ValueError(f"horizon T must be an integer in [1, {MAX_HORIZON}] steps, got "
                             f"{T!r}")
        if not (isinstance(N, int) and N >= 4):
            raise ValueError(f"the polygons need N >= 4 sides, got {N!r}")
        if self.acceleration_model not in ("disc", "v0"):
            raise ValueError(f'acceleration_model must be "disc" or "v0", got '
                             f'{self.acceleration_model!r}')
        x0 = np.asarray(self.x_init, dtype=float).reshape(-1)
        if x0.shape != (6,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x_init must be 6 finite numbers, got {self.x_init!r}")
        self.x_init = x0
        self.previous_velocity = np.asarray(self.previous_velocity, dtype=float).reshape(3)
        overshoot = 1.0 / math.cos(math.pi / N) - 1.0
        for m in veh.maneuvers:
            if overshoot >= m.speed_tolerance:
                raise ValueError(
                    f"with N = {N} sides the entry polygon of eq. (34a) admits speeds "
                    f"{100 * overshoot:.2f}% above v_in of {m.name}, beyond its "
                    f"{100 * m.speed_tolerance:g}% tolerance; use more sides")
        if self.obstacle_rows not in OBSTACLE_ROWS:
            raise ValueError(f"obstacle_rows must be one of {OBSTACLE_ROWS}, got "
                             f"{self.obstacle_rows!r}")
        self.prob = pulp.LpProblem(self.name, pulp.LpMinimize)
        self.axes = (0, 1) if veh.planar else (0, 1, 2)
        self.normals = polygon_normals(N)
        self.shrink = math.cos(math.pi / N)
        if self.parametric and (self.region is None or self.fixed is not None or self.prune):
            raise ValueError("a parametric model needs a region, no fixed strategy and no "
                             "pruning (prune=False)")
        # a parametric model knows no speed: the reaches are those of the fastest state
        self.speed0 = veh.v_max if self.parametric else math.hypot(x0[3], x0[4])
        self.v_ref = max(self.speed0, veh.v_floor)
        self.step0_rows: list[tuple[str, int, str, int]] = []
        """Parametric: ``(row name, mode, kind, normal)`` of the step-0 acceleration rows
        ``n . a_0 <= c`` built with ``c = 0``; kind ``"a"``/``"b"`` the lens circles of eq.
        (31a-b), ``"m"`` eq. (32)'s magnitude (:func:`step0_bound` gives ``c``)."""
        self.groups: list[tuple[np.ndarray, np.ndarray, list[int]]] = []
        for l in range(veh.n_modes):
            for A, B, members in self.groups:
                if np.array_equal(A, veh.A(l)) and np.array_equal(B, veh.B(l)):
                    members.append(l)
                    break
            else:
                self.groups.append((veh.A(l), veh.B(l), [l]))
        self.hull = len(self.groups) == 1
        self.merged = self.acceleration_model == "disc"
        """Beyond step 0 the disc model gives every mode the same rows (the smallest disc, the
        overall speed polygon), so the modes are merged there: no mode or minimum-speed
        binaries for ``i >= 1`` (section VI pruning); the environment schedules the mode."""
        """All modes share ``(A, B)``: steps use the convex-hull form of the LTI/maneuver choice."""
        self._copies: dict[int, tuple] = {}
        self._families: dict[str, tuple[Callable, Callable, Sequence[int], float]] = {}
        self.constrained: set[tuple[str, int, int]] = set()
        """``(family, k, i)``: obstacle-steps whose rows are in the model."""
        self.terminal_cells: list[Any] = []
        """The cost-to-go cells and nodes the terminal's binaries choose among, in their
        order (:func:`ltima.experts.terminal.cost_to_go_objective` sets them)."""
        self.terminal_nodes: list[int] = []
        self.terminal_args: tuple[Expr, bool, float] | None = None
        """A parametric model's ``(arrived, dynamic, speed_weight)`` for the terminal blocks its
        caller adds
        (:func:`ltima.experts.terminal.cost_to_go_rows`)."""
        self.arrived: dict[int, Expr] = {}
        """Step ``i`` -> an expression in binaries that is 1 when the plan has arrived at or
        before ``p_i`` (eq. 16's ``sum_{k <= i} r_k``); set before the constraint families."""
        self._build_variables()

    # -- variables ----------------------------------------------------------------------------
    def _build_variables(self) -> None:
        veh, T, x0, world = self.vehicle, self.horizon, self.x_init, self.world
        band = world.geometry.band
        self.p: list[list[Expr]] = [[float(x0[a]) for a in range(3)]]
        self.v: list[list[Expr]] = [[float(x0[3 + a]) for a in range(3)]]
        if self.parametric:  # columns, bounded per state by the caller
            assert self.region is not None
            self.p = [[self.var(f"p_0_{'xyz'[a]}", *self._region_bounds(a)) if a in self.axes
                       else 0.0 for a in range(3)]]
            self.v = [[self.var(f"v_0_{'xyz'[a]}", -veh.v_max, veh.v_max) if a in self.axes
                       else 0.0 for a in range(3)]]
        for i in range(1, T + 1):
            row_p, row_v = [], []
            for a in range(3):
                if a not in self.axes:
                    row_p.append(0.0)
                    row_v.append(0.0)
                    continue
                reach = self.move_reach if a < 2 else self.step_reach
                lo, hi = x0[a] - i * reach, x0[a] + i * reach
                if self.parametric:
                    lo, hi = self._region_bounds(a)
                if a == 1:
                    lo, hi = max(lo, band[0]), min(hi, band[1])
                row_p.append(self.var(f"p_{i}_{'xyz'[a]}", lo, hi))
                row_v.append(self.var(f"v_{i}_{'xyz'[a]}", -veh.v_max, veh.v_max))
            self.p.append(row_p)
            self.v.append(row_v)
        vz = veh.climb
        self.u = [[self.var(f"u_{i}_{'xyz'[a]}", -veh.v_max, veh.v_max)
                   if a in (0, 1) else
                   (self.var(f"u_{i}_z", vz.climb_rate_min, vz.climb_rate_max)
                    if a in self.axes else 0.0)
                   for a in range(3)] for i in range(T)]
        # modes b[i][l] and maneuvers d[i][m]; i = 0 fixed by the known state
        allowed0 = (set(range(veh.n_modes)) if self.parametric
                    else set(veh.applicable_modes(self.speed0)))
        self.mode_ok = [self._reachable_modes(i) for i in range(T)]
        self.man_ok = [self._possible_maneuvers(i) for i in range(T)]
        self.b: list[list[Expr]] = []
        self.d: list[list[Expr]] = []
        for i in range(T):
            row = []
            for l in range(veh.n_modes):
                if i == 0 and len(allowed0) == 1:
                    row.append(1.0 if l in allowed0 else 0.0)
                elif (i == 0 and l not in allowed0) or l not in self.mode_ok[i] or (
                        i > 0 and self.merged):
                    row.append(0.0)
                else:
                    row.append(self.binary(f"b_{i}_{l}"))
            self.b.append(row)
            self.d.append([self.binary(f"d_{i}_{m}")
                           if m in self.man_ok[i] else 0.0 for m in range(veh.n_maneuvers)])
        # velocity sector of step i >= 1 for eq. (29), in a logarithmic (Gray) code:
        # ceil(log2 N) binaries per step instead of N
        need_sector = any(m.v_min > 0 for m in veh.modes) and not self.merged
        bits = max(1, math.ceil(math.log2(self.n_sides)))
        gray = [n ^ (n >> 1) for n in range(self.n_sides)]
        self.sector_codes = [[(g >> k) & 1 for k in range(bits)] for g in gray]
        self.sector_bits: list[list[Any] | None] = [None]
        self.sector_bits += [self.sector_code(f"s_{i}") if need_sector else None
                             for i in range(1, T)]

    def _region_bounds(self, a: int) -> tuple[float, float]:
        """A parametric model's bounds on position axis ``a`` (the region; z: the step reach
        times the horizon around 0)."""
        assert self.region is not None
        if a == 2:
            return -self.horizon * self.step_reach, self.horizon * self.step_reach
        return float(self.region[a]), float(self.region[a + 2])

    @functools.cached_property
    def step_reach(self) -> float:
        """Largest planar displacement of one step [m]: an LTI step or any maneuver's path
        (computed once; every dynamics row asks for it)."""
        veh = self.vehicle
        reach = veh.v_max * veh.dt
        for m in veh.maneuvers:
            pts = np.vstack([m.body_samples(), [[m.dx_h, m.dy_h, m.dz]]])
            reach = max(reach, float(np.hypot(pts[:, 0], pts[:, 1]).max()) * 1.05)
        return reach

    @functools.cached_property
    def move_reach(self) -> float:
        """Largest planar distance between ``p_i`` and ``p_{i+1}`` [m]: an LTI step at top speed
        or a maneuver's end displacement (``|c_m| |v_i|``, shorter than its path's excursion,
        which only the maneuver's own samples take, within :attr:`step_reach` of ``p_i``)."""
        veh = self.vehicle
        speed = max(veh.v_max, self.speed0)
        reach = max((abs(veh.A(l)[0, 3]) + abs(veh.B(l)[0, 0])) * speed
                    for l in range(veh.n_modes))
        for m in veh.maneuvers:
            reach = max(reach, abs(m.c) * m.v_in * 1.05)
        return min(reach, self.step_reach)

    def slowest_speed(self, i: int) -> float:
        """Lowest planar speed reachable at state ``i`` (braking at the largest acceleration)."""
        if not self.prune:
            return 0.0
        a = max(m.a_max for m in self.vehicle.modes) * self.vehicle.dt * i
        return max(self.speed0 - a, 0.0)

    def _reachable_modes(self, i: int) -> set[int]:
        """Modes whose speed range can be met at step ``i`` (Section VI pruning)."""
        veh = self.vehicle
        if not self.prune:
            return set(range(veh.n_modes))
        a = max(m.a_max for m in veh.modes) * veh.dt * i
        fastest = max([self.speed0] + [m.v_ex for m in veh.maneuvers])
        lo, hi = max(self.speed0 - a, 0.0), fastest + a if i > 0 else self.speed0
        return {l for l, m in enumerate(veh.modes) if m.v_min <= hi + 1e-9 and m.v_max >= lo - 1e-9}

    def _possible_maneuvers(self, i: int) -> set[int]:
        """Maneuvers that may start at step ``i``: entry conditions now (i = 0), an entry speed
        reachable in time and a path that fits the street at some heading (Section VI)."""
        veh = self.vehicle
        out = set()
        for m, man in enumerate(veh.maneuvers):
            if i == 0:
                if self.parametric or veh.entry_violation(self.x_init, self.previous_velocity,
                                                          m) is None:
                    out.add(m)
                continue
            if self.prune:
                a = max(md.a_max for md in veh.modes) * veh.dt * i
                if abs(man.v_in - self.speed0) > a + man.v_in * man.speed_tolerance:
                    continue
                if not self._fits_street(m):
                    continue
            out.add(m)
        return out

    def _fits_street(self, m: int) -> bool:
        if self.world.street is None:
            return True
        band = self.world.geometry.band
        return _narrowest_sweep(self.vehicle.maneuvers[m]) <= band[1] - band[0] + 1e-9

    # -- helpers ------------------------------------------------------------------------------
    def var(self, name: str, low: float | None = None, up: float | None = None) -> pulp.LpVariable:
        return self.prob.add_variable(name, low, up)

    def binary(self, name: str) -> Expr:
        if self.fixed is None:
            return self.prob.add_variable(name, 0, 1, cat=pulp.LpBinary)
        if callable(self.fixed):
            value = self.fixed(self, name)
            if value is None:  # left to the LP: relaxed to [0, 1]
                return self.prob.add_variable(name, 0, 1)
            if value == FREE:  # left to the solver: a binary
                return self.prob.add_variable(name, 0, 1, cat=pulp.LpBinary)
        elif name not in self.fixed:
            raise ValueError(f"the strategy has no value for the binary {name!r}")
        else:
            value = self.fixed[name]
        if name.startswith("d_") and value:
            # a maneuver flown is a column fixed to 1, not the constant: the families build a
            # constant maneuver binary as one that cannot be flown (pruned), so the step's
            # jump, entry and path rows would be missing and the step flown as an LTI step
            return self.prob.add_variable(name, 1, 1)
        return float(value)

    def X(self, i: int) -> list[Expr]:
        return self.p[i] + self.v[i]

    def lti_copy(self, i: int) -> tuple[list[Expr], Expr, dict[int, list[Expr]]]:
        """Disaggregated velocity of step ``i``: ``v_i = z^L + sum_m z^m``.

        ``z^m`` is ``v_i`` when maneuver m is flown and 0 otherwise (``|z^m| <= v_max d_im``),
        ``z^L`` likewise for the LTI step (``|z^L| <= v_max (1 - sum_m d_im)``). Returns
        ``(z^L, 1 - sum_m d_im, {m: z^m})``; without live maneuvers ``z^L = v_i``.
        """
        if i in self._copies:
            return self._copies[i]
        veh = self.vehicle
        live = [m for m in range(veh.n_maneuvers) if not is_constant(self.d[i][m])]
        if not live:
            self._copies[i] = (list(self.v[i]), 1.0, {})
            return self._copies[i]
        vb = veh.v_max
        on = 1 - pulp.lpSum(self.d[i][m] for m in live)
        zm: dict[int, list[Expr]] = {}
        for m in live:
            zm[m] = [self.var(f"zm_{i}_{m}_{'xyz'[a]}", -vb, vb) if a in self.axes else 0.0
                     for a in range(3)]
            for a in self.axes:
                self.add(zm[m][a] <= vb * self.d[i][m], f"hull_zm_up_i{i}_m{m}_{'xyz'[a]}")
                self.add(-zm[m][a] <= vb * self.d[i][m], f"hull_zm_lo_i{i}_m{m}_{'xyz'[a]}")
        zl: list[Expr] = []
        for a in range(3):
            if a not in self.axes:
                zl.append(0.0)
                continue
            z = self.v[i][a] - pulp.lpSum(zm[m][a] for m in live)
            self.add(z <= vb * on, f"hull_zl_up_i{i}_{'xyz'[a]}")
            self.add(-z <= vb * on, f"hull_zl_lo_i{i}_{'xyz'[a]}")
            zl.append(z)
        self._copies[i] = (zl, on, zm)
        return self._copies[i]

    def sector_code(self, name: str) -> list[pulp.LpVariable]:
        """``ceil(log2 N)`` binaries ``name_k`` selecting one of the N polygon sectors in a Gray
        code (adjacent sectors differ in one bit); the codes that name no sector are cut off."""
        bits = [self.binary(f"{name}_{k}") for k in range(len(self.sector_codes[0]))]
        used = {tuple(c) for c in self.sector_codes}
        for g in range(2 ** len(bits)):
            code = [(g >> k) & 1 for k in range(len(bits))]
            if tuple(code) not in used:
                self.add(hamming(bits, code) >= 1, f"{name}_no_code{g}")
        return bits

    def not_sector(self, i: int, n: int) -> Expr:
        """0 when step i's velocity sector is n, >= 1 otherwise (Hamming distance of the codes)."""
        bits = self.sector_bits[i]
        assert bits is not None  # (steps without a sector code have no such row)
        return hamming(bits, self.sector_codes[n])

    def after_arrival(self, i: int) -> Expr:
        """1 when step ``i`` (``p_i`` to ``p_{i+1}``) is flown after the plan's arrival, else 0:
        the episode has ended there, so no obstacle row binds that step."""
        return self.arrived.get(i, 0.0)

    def sum_d(self, i: int) -> Expr:
        return pulp.lpSum(self.d[i]) if any(not is_constant(x) for x in self.d[i]) else 0.0

    def add_relaxed(self, expr: Expr, off: Expr, name: str, bound: float | None = None) -> None:
        """Add ``expr <= M * off`` with ``M`` the upper bound of ``expr`` (skip if redundant).

        ``off`` is an affine expression in binaries that is 0 when the row must hold and >= 1
        when it may be dropped. ``M`` is the interval bound of ``expr`` over the variable bounds,
        or ``bound`` where the caller knows a tighter valid one.
        """
        switched_off = is_constant(off) and expr_value(off) >= 1.0 - 1e-9
        if switched_off:  # (before the bounds: a fixed strategy switches most rows off)
            return
        lo, hi = expr_bounds(expr)
        if bound is not None:
            hi = min(hi, bound)
        # a row on known values only (the current state) holds within the env's touching
        # tolerance: a plan that ended on a margin's corner leaves the vehicle 1e-7 m inside it
        if hi <= (CONSTANT_ROW_TOL if is_constant(expr) else 1e-12):
            return  # holds for every value in the bounds
        if is_constant(off):
            if is_constant(expr):
                raise Infeasible(name)
            self.prob.addConstraint(pulp.LpConstraint(lin([(1.0, expr)]), pulp.LpConstraintLE,
                                                      name, 0.0))
            return
        if not math.isfinite(hi):
            raise ValueError(f"row {name} has an unbounded left side; bound its variables")
        row = lin([(1.0, expr), (-hi, off)])
        self.prob.addConstraint(pulp.LpConstraint(row, pulp.LpConstraintLE, name, 0.0))

    def row_bound(self, a_row: np.ndarray, b_row: np.ndarray | None, r: int) -> float:
        """Valid bound on ``|x_{i+1}[r] - a_row x_i - b_row u_i|`` for any step of the automaton.

        Position rows: the next position differs from the current one by at most the move
        reach (planar) or the step reach (z), so only the velocity and command terms add to it
        (much tighter than the bounds of the absolute positions, which grow with i). Velocity
        rows: speeds are <= v_max.
        """
        veh = self.vehicle
        coef = np.array(a_row, dtype=float)
        if r < 3:
            coef[r] -= 1.0  # x_{i+1}[r] - x_i[r] is bounded by the reach
            total = self.move_reach if r < 2 else self.step_reach
        else:
            total = veh.v_max
        total += float(np.abs(coef).sum()) * veh.v_max
        if b_row is not None:
            total += float(np.abs(b_row).sum()) * veh.v_max
        return total

    def add(self, constraint: Any, name: str) -> None:
        if self.fixed is not None:  # a fixed strategy's rows on constants: checked, not added
            if isinstance(constraint, bool) or (isinstance(constraint, pulp.LpConstraint)
                                                and len(constraint) == 0):
                holds = constraint if isinstance(constraint, bool) else \
                    row_slack(constraint) >= -1e-9
                if not holds:
                    raise Infeasible(name)
                return
        self.prob += constraint, name

    def velocity_dot(self, i: int, normal: np.ndarray, which: str = "v") -> Expr:
        vec = self.v[i] if which == "v" else self.u[i]
        return lin([(float(normal[0]), vec[0]), (float(normal[1]), vec[1])])

    # -- solution -----------------------------------------------------------------------------
    def values(self) -> dict[str, Any]:
        T = self.horizon
        states = np.array([[expr_value(e) for e in self.X(i)] for i in range(T + 1)])
        commands = np.array([[expr_value(e) for e in self.u[i]] for i in range(T)])
        modes = [self.vehicle.mode_of(states[i]) if (self.merged and i > 0)
                 else int(np.argmax([expr_value(b) for b in self.b[i]])) for i in range(T)]
        maneuvers = []
        for i in range(T):
            vals = [expr_value(d) for d in self.d[i]]
            maneuvers.append(int(np.argmax(vals)) if vals and max(vals) > 0.5 else None)
        return {"states": states, "commands": commands, "modes": modes, "maneuvers": maneuvers}


@functools.lru_cache(maxsize=64)
def _narrowest_sweep(man) -> float:
    """Smallest width across the street that maneuver ``man``'s planar path can take, over all
    entry headings (0.5 deg grid): wider than the free band, it cannot fit (Section VI)."""
    pts = np.vstack([[0.0, 0.0, 0.0], man.body_samples(), [man.dx_h, man.dy_h, man.dz]])
    heading = np.linspace(0.0, 2.0 * np.pi, 721)[:, None]
    # body (right, forward) -> inertial y for a vehicle heading `heading` from +x
    y = pts[None, :, 1] * np.sin(heading) - pts[None, :, 0] * np.cos(heading)
    return float((y.max(axis=1) - y.min(axis=1)).min())


# ==== constraint families =====================================================================


def eq12_mode_selection(f: Formulation) -> None:
    """Eq. (12): exactly one LTI mode at the start of every step, ``sum_l b_il = 1``."""
    for i in range(f.horizon):
        if any(not is_constant(b) for b in f.b[i]):
            f.add(pulp.lpSum(f.b[i]) == 1, f"eq12_one_mode_i{i}")


def eq13_maneuver_transitions(f: Formulation) -> None:
    """Eq. (13), (33): ``x_{i+1} = C_m x_i + d_m`` when ``d_im = 1``; at most one maneuver."""
    veh = f.vehicle
    rows = [0, 1, 3, 4] if veh.planar else list(range(6))
    for i in range(f.horizon):
        live = [m for m in range(veh.n_maneuvers) if not is_constant(f.d[i][m])]
        if len(live) > 1:
            f.add(pulp.lpSum(f.d[i][m] for m in live) <= 1, f"eq13_one_maneuver_i{i}")
        if f.hull:
            continue  # the jump is part of eq14's convex-hull rows
        for m in live:
            C, dvec = maneuver_maps(veh.maneuvers[m], veh.planar)[0]
            x, nxt = f.X(i), f.X(i + 1)
            for r in rows:
                expr = nxt[r] - pulp.lpSum(float(C[r, c]) * x[c] for c in range(6)
                                           if C[r, c] != 0) - float(dvec[r])
                off = 1 - f.d[i][m]
                m_row = f.row_bound(C[r], None, r)
                f.add_relaxed(expr, off, f"eq13_jump_up_i{i}_m{m}_r{r}", m_row)
                f.add_relaxed(-expr, off, f"eq13_jump_lo_i{i}_m{m}_r{r}", m_row)


def eq14_lti_dynamics(f: Formulation) -> None:
    """Eq. (14): ``x_{i+1} = A_l x_i + B_l u_i`` in the active mode, relaxed during maneuvers.

    When all modes share ``(A, B)`` (both X-Cell modes do) the choice between the LTI step and
    the maneuvers of eq. (13) is written as its convex hull instead of big-M rows:
    ``v_{i+1} = A_vv z^L + B_v u_i + sum_m C_m,vv z^m`` and
    ``p_{i+1} = p_i + A_pv z^L + B_p u_i + sum_m (C_m,pv z^m + d_m,p d_im)`` with the copies of
    :meth:`Formulation.lti_copy`; ``|u_i| <= v_max (1 - sum_m d_im)``. Exact for integer
    ``d`` and the tightest linear relaxation of the disjunction (no fractional teleporting).
    """
    veh = f.vehicle
    rows = [0, 1, 3, 4] if veh.planar else list(range(6))
    if f.hull:
        A, B, _ = f.groups[0]
        for i in range(f.horizon):
            zl, on, zm = f.lti_copy(i)
            u, nxt = f.u[i], f.X(i + 1)
            if zm:
                for a in f.axes:
                    f.add(u[a] <= veh.v_max * on, f"hull_u_up_i{i}_{'xyz'[a]}")
                    f.add(-u[a] <= veh.v_max * on, f"hull_u_lo_i{i}_{'xyz'[a]}")
            for r in rows:
                terms = [float(A[r, 3 + c]) * zl[c] for c in range(3) if A[r, 3 + c]]
                terms += [float(B[r, c]) * u[c] for c in range(3) if B[r, c]]
                for m, z in zm.items():
                    C, dvec = maneuver_maps(veh.maneuvers[m], veh.planar)[0]
                    terms += [float(C[r, 3 + c]) * z[c] for c in range(3) if C[r, 3 + c]]
                    if dvec[r]:
                        terms.append(float(dvec[r]) * f.d[i][m])
                base = f.p[i][r] if r < 3 else 0.0  # A_pp = C_pp = I: positions integrate
                f.add(nxt[r] == base + pulp.lpSum(terms), f"eq14_hull_i{i}_r{r}")
        return
    for i in range(f.horizon):
        x, u, nxt = f.X(i), f.u[i], f.X(i + 1)
        for g, (A, B, members) in enumerate(f.groups):
            off = 1 - pulp.lpSum(f.b[i][l] for l in members) + f.sum_d(i)
            for r in rows:
                expr = (nxt[r] - pulp.lpSum(float(A[r, c]) * x[c] for c in range(6) if A[r, c])
                        - pulp.lpSum(float(B[r, c]) * u[c] for c in range(3) if B[r, c]))
                m_row = f.row_bound(A[r], B[r], r)
                f.add_relaxed(expr, off, f"eq14_lti_up_i{i}_g{g}_r{r}", m_row)
                f.add_relaxed(-expr, off, f"eq14_lti_lo_i{i}_g{g}_r{r}", m_row)


def eq27_speed_max(f: Formulation) -> None:
    """Eq. (27): ``v_i . n <= v_max,l cos(pi/N)`` in mode l; ``v_T`` within the overall
    ``v_max``."""
    veh = f.vehicle
    for i in range(1, f.horizon + 1):
        for n, normal in enumerate(f.normals):
            dot = f.velocity_dot(i, normal)
            if i < f.horizon and not f.merged:
                for l, mode in enumerate(veh.modes):
                    if is_constant(f.b[i][l]) and expr_value(f.b[i][l]) == 0.0:
                        continue
                    f.add_relaxed(lin([(1.0, dot)], -mode.v_max * f.shrink), 1 - f.b[i][l],
                                  f"eq27_speed_max_i{i}_l{l}_n{n}")
            else:
                f.add_relaxed(lin([(1.0, dot)], -veh.v_max * f.shrink), 0.0,
                              f"eq27_speed_max_i{i}_n{n}")


def eq28_command_bound(f: Formulation) -> None:
    """Eq. (28): ``u_i . n <= v_max cos(pi/N)``, the command polygon inside eq. (22)."""
    veh = f.vehicle
    for i in range(f.horizon):
        for n, normal in enumerate(f.normals):
            f.add_relaxed(lin([(1.0, f.velocity_dot(i, normal, "u"))], -veh.v_max * f.shrink),
                          0.0, f"eq28_command_i{i}_n{n}")


def eq29_speed_min(f: Formulation) -> None:
    """Eq. (29): ``v_i . n >= v_min,l`` for the active sector n (so ``|v| >= v_min``).

    The paper's N binaries with ``sum c <= N - 1`` become one sector per step in a Gray code of
    ``ceil(log2 N)`` binaries. Rows for steps at which the speed cannot have fallen below
    ``v_min`` yet are left out, and none are needed where the modes are merged.
    """
    veh = f.vehicle
    for i in range(1, f.horizon):
        if f.sector_bits[i] is None:
            continue
        slowest = f.slowest_speed(i)
        for l, mode in enumerate(veh.modes):
            if mode.v_min <= slowest or (is_constant(f.b[i][l]) and expr_value(f.b[i][l]) == 0.0):
                continue  # cannot be slower than v_min by then: the row is redundant
            for n, normal in enumerate(f.normals):
                f.add_relaxed(mode.v_min - f.velocity_dot(i, normal),
                              f.not_sector(i, n) + (1 - f.b[i][l]),
                              f"eq29_speed_min_i{i}_l{l}_n{n}")


def eq23_30_climb(f: Formulation) -> None:
    """Eq. (23a) via the bounds of ``u_z``; eq. (30): ``zdd_min <= (vz_{i+1} - vz_i)/dt <=
    zdd_max``."""
    veh = f.vehicle
    if veh.planar:
        return
    c = veh.climb
    for i in range(f.horizon):
        acc = (f.v[i + 1][2] - f.v[i][2]) * (1.0 / veh.dt)
        f.add_relaxed(acc - c.climb_accel_max, f.sum_d(i), f"eq30_climb_acc_max_i{i}")
        f.add_relaxed(c.climb_accel_min - acc, f.sum_d(i), f"eq30_climb_acc_min_i{i}")


def eq31_32_acceleration(f: Formulation) -> None:
    """Eq. (31a-b) two-circle profile and eq. (32) magnitude bound, in the active mode.

    ``a_i = (v_{i+1} - v_i) / dt``; the circles' centres ``+-alpha e`` with ``e = v_i / v0``
    (``v_perp_i / v0`` when ``a_fwd >= a_lat``), ``v0 = |v_0|``. At ``i = 0`` this is the
    environment's exact profile; below ``v_floor`` it is the disc of radius ``min(a_fwd, a_lat)``.
    For ``i >= 1`` the ``acceleration_model`` decides: the paper's ``v0`` substitution, whose
    circles drift apart and leave no room to accelerate when ``|v_i| >> v0`` (a slow start),
    or the disc of radius ``min(a_fwd, a_lat)``, which lies inside the lens at every speed.
    Radii shrink by ``cos(pi/N)`` (inscribed polygons).
    """
    from ltima_gym.modes import acceleration_circles

    veh = f.vehicle
    for i in range(f.horizon):
        if f.hull:
            # the LTI copy's own velocity change, in perspective form (radii times 1 - sum d)
            zl, on, _ = f.lti_copy(i)
            A, B, _ = f.groups[0]
            ax = lin([((A[3, 3] - 1.0) / veh.dt, zl[0]), (B[3, 0] / veh.dt, f.u[i][0])])
            ay = lin([((A[4, 4] - 1.0) / veh.dt, zl[1]), (B[4, 1] / veh.dt, f.u[i][1])])
            vx, vy = zl[0], zl[1]
            lti_off = 0.0
        else:
            ax = lin([(1.0 / veh.dt, f.v[i + 1][0]), (-1.0 / veh.dt, f.v[i][0])])
            ay = lin([(1.0 / veh.dt, f.v[i + 1][1]), (-1.0 / veh.dt, f.v[i][1])])
            vx, vy, on = f.v[i][0], f.v[i][1], 1.0
            lti_off = f.sum_d(i)
        use_disc = (i == 0 and f.speed0 < veh.v_floor) or (i > 0 and f.acceleration_model == "disc")
        if f.merged and i > 0:
            radius = min(disc_radius(m, f.shrink) for m in veh.modes)
            for n, (sx, cy) in enumerate(f.normals):
                f.add_relaxed(lin([(float(sx), ax), (float(cy), ay), (-radius, on)]), lti_off,
                              f"eq32_disc_i{i}_n{n}")
            continue
        if f.parametric and i == 0:
            _step0_parametric(f, ax, ay, lti_off)
            continue
        for l, mode in enumerate(veh.modes):
            if is_constant(f.b[i][l]) and expr_value(f.b[i][l]) == 0.0:
                continue
            off = (1 - f.b[i][l]) + lti_off
            alpha, beta, along = acceleration_circles(mode)
            ex, ey = (vx, vy) if along else (lin([(-1.0, vy)]), vx)
            k = alpha / f.v_ref
            radius = disc_radius(mode, f.shrink)
            for n, (sx, cy) in enumerate(f.normals):
                sx, cy = float(sx), float(cy)
                if use_disc:
                    f.add_relaxed(lin([(sx, ax), (cy, ay), (-radius, on)]), off,
                                  f"eq32_disc_i{i}_l{l}_n{n}")
                    continue
                ke = [(-k * sx, ex), (-k * cy, ey)]
                f.add_relaxed(lin([(sx, ax), (cy, ay), *ke, (-beta * f.shrink, on)]),
                              off, f"eq31a_circle_i{i}_l{l}_n{n}")
                f.add_relaxed(lin([(sx, ax), (cy, ay), *[(-c, e) for c, e in ke],
                                   (-beta * f.shrink, on)]),
                              off, f"eq31b_circle_i{i}_l{l}_n{n}")
                f.add_relaxed(lin([(sx, ax), (cy, ay), (-mode.a_max * f.shrink, on)]), off,
                              f"eq32_magnitude_i{i}_l{l}_n{n}")


def _step0_parametric(f: Formulation, ax: Expr, ay: Expr, lti_off: Expr) -> None:
    """Step 0's acceleration rows of every mode as ``n . a_0 <= c``, built with ``c = 0`` (the
    state's lens or disc gives ``c``: :func:`step0_bound`); relaxed by the mode's binary."""
    for l in range(f.vehicle.n_modes):
        off = (1 - f.b[0][l]) + lti_off
        for n, (sx, cy) in enumerate(f.normals):
            for kind in ("a", "b", "m"):
                name = f"eq31p_i0_l{l}_n{n}_{kind}"
                f.add_relaxed(lin([(float(sx), ax), (float(cy), ay)]), off, name)
                f.step0_rows.append((name, l, kind, n))


def step0_bound(f: Formulation, velocity: np.ndarray, mode: int, kind: str, n: int) -> float:
    """The right-hand side ``c`` of a parametric model's step-0 row ``(mode, kind, n)`` at a
    state of planar velocity ``velocity``: what :func:`eq31_32_acceleration` builds at that
    state (the lens of eq. 31a-b and eq. 32's magnitude, or the disc below ``v_floor``)."""
    return step0_lens(f.vehicle, f.shrink, f.normals[n], velocity, mode, kind)


def step0_lens(vehicle: Vehicle, shrink: float, normal: np.ndarray, velocity: np.ndarray,
               mode: int, kind: str) -> float:
    """:func:`step0_bound` for one polygon normal, from the vehicle and the polygons' shrink
    (:class:`Step0Bounds` of that one row)."""
    return float(Step0Bounds(vehicle, shrink, [(mode, kind, normal)])(velocity)[0])


class Step0Bounds:
    """The right-hand sides of many step-0 rows ``(mode, kind, normal)`` at a velocity: the
    lens of eq. (31a-b) (``kind`` ``"a"``, ``"b"``) or eq. (32)'s magnitude (``"m"``) in the
    mode's frame, the disc below ``v_floor``; the per-row constants taken once."""

    def __init__(self, vehicle: Vehicle, shrink: float,
                 rows: Sequence[tuple[int, str, np.ndarray]]) -> None:
        from ltima_gym.modes import acceleration_circles

        self.v_floor = vehicle.v_floor
        circles = [acceleration_circles(m) for m in vehicle.modes]
        modes = [l for l, _, _ in rows]
        self.alpha = np.array([circles[l][0] for l in modes], dtype=float)
        self.beta = np.array([circles[l][1] * shrink for l in modes], dtype=float)
        self.along = np.array([bool(circles[l][2]) for l in modes])
        self.magnitude = np.array([vehicle.modes[l].a_max * shrink for l in modes], dtype=float)
        self.disc = np.array([disc_radius(vehicle.modes[l], shrink) for l in modes], dtype=float)
        normals = np.array([np.asarray(n, dtype=float)[:2] for *_, n in rows]).reshape(-1, 2)
        self.sx, self.cy = normals[:, 0].copy(), normals[:, 1].copy()
        kinds = np.array([kind for _, kind, _ in rows])
        self.a, self.b = kinds == "a", kinds == "b"

    def __call__(self, velocity: np.ndarray) -> np.ndarray:
        vx, vy = float(velocity[0]), float(velocity[1])
        speed = math.hypot(vx, vy)
        if speed < self.v_floor:
            return self.disc.copy()
        ex = np.where(self.along, vx, -vy)
        ey = np.where(self.along, vy, vx)
        lens = (self.alpha / max(speed, self.v_floor)) * (self.sx * ex + self.cy * ey)
        return np.where(self.a, self.beta + lens, np.where(self.b, self.beta - lens,
                                                           self.magnitude))


def disc_radius(mode, shrink: float) -> float:
    """Radius of the direction-free disc of ``mode`` for steps ``i >= 1``.

    It must not be looser than the polygonal lens of step 0, or a plan could keep promising an
    acceleration that step 0 never allows (a receding-horizon live-lock): it is the smaller
    half-axis of the shrunk lens.
    """
    from ltima_gym.modes import acceleration_circles

    alpha, beta, _ = acceleration_circles(mode)
    return min(mode.a_min * shrink, beta * shrink - alpha,
               math.sqrt(max((beta * shrink) ** 2 - alpha ** 2, 0.0)))


def eq34_entry_speed(f: Formulation) -> None:
    """Eq. (34a-b): entry speed in ``[v_in (1 - tol/2), v_in / cos(pi/N)]`` when m starts.

    (34a) as in the paper, ``v . n <= v_in`` for all n; (34b) ``v . n >= v_in (1 - tol/2)`` in
    the active sector, half the environment's tolerance below ``v_in`` rather than at ``v_in``
    exactly, so that a speed one step of acceleration short of ``v_in`` (the first-order loop
    never quite gets there) still enters. The band lies inside the environment's tolerance,
    which ``Formulation`` checks. At ``i = 0`` the conditions are evaluated on the known state.
    """
    veh = f.vehicle
    for i in range(1, f.horizon):
        live = [m for m in range(veh.n_maneuvers) if not is_constant(f.d[i][m])]
        if not live:
            continue
        # the paper's (34c) sector binaries c_imn, one-hot per maneuver, become one sector per
        # step in a Gray code (one maneuver at most starts at a step, all from v_i), all zero
        # when none starts
        code = f.sector_code(f"e_{i}")
        for k, z in enumerate(code):
            f.add(z <= f.sum_d(i), f"eq34c_sector_off_i{i}_e_{i}_{k}")  # (= z.name)
        distance = [hamming(code, f.sector_codes[n]) for n in range(f.n_sides)]
        dots = [f.velocity_dot(i, normal) for normal in f.normals]
        for m in live:
            man = veh.maneuvers[m]
            top = man.v_in
            bottom = man.v_in * (1.0 - 0.5 * man.speed_tolerance)
            if i >= 2:  # a later start leaves the next decision's rows slack (ENTRY_MARGIN)
                bottom += f.entry_margin * man.v_in * man.speed_tolerance
            off_m = 1 - f.d[i][m]
            for n, dot in enumerate(dots):
                f.add_relaxed(lin([(1.0, dot)], -top), off_m, f"eq34a_entry_max_i{i}_m{m}_n{n}")
                f.add_relaxed(lin([(-1.0, dot)], bottom),
                              lin([(1.0, distance[n]), (-1.0, f.d[i][m])], 1.0),
                              f"eq34b_entry_min_i{i}_m{m}_n{n}")


def eq35_entry_steady(f: Formulation) -> None:
    """Eq. (35): zero acceleration over the step before a maneuver, and level flight.

    Held to half the maneuver's tolerance per axis (``|dv_a| <= tol dt / (2 sqrt 2)``), so the
    environment's tolerance check always accepts the planned entry.
    """
    veh = f.vehicle
    for i in range(1, f.horizon):
        for m, man in enumerate(veh.maneuvers):
            if is_constant(f.d[i][m]):
                continue
            off = 1 - f.d[i][m]
            eps = 0.5 * man.accel_tolerance * veh.dt / math.sqrt(2.0)
            if i >= 2:
                eps *= 1.0 - f.entry_margin
            for a in (0, 1):
                dv = f.v[i][a] - f.v[i - 1][a]
                f.add_relaxed(dv - eps, off, f"eq35_steady_up_i{i}_m{m}_{'xy'[a]}")
                f.add_relaxed(-dv - eps, off, f"eq35_steady_lo_i{i}_m{m}_{'xy'[a]}")
            if not veh.planar:
                tol = 0.5 * man.climb_tolerance
                f.add_relaxed(f.v[i][2] - tol, off, f"eq35_level_up_i{i}_m{m}")
                f.add_relaxed(-f.v[i][2] - tol, off, f"eq35_level_lo_i{i}_m{m}")


def street_walls(f: Formulation) -> None:
    """The corridor: every trajectory point inside the street's free band (convex, no binaries).

    The band is imposed through the bounds of ``p_y``; maneuver samples are held by eq. (38).
    """
    # The y bounds set in Formulation._build_variables already encode the band for p_1..p_T.
    for i in range(1, f.horizon + 1):
        y = f.p[i][1]
        if isinstance(y, pulp.LpVariable) and y.lowBound is not None and y.upBound is not None:
            if y.lowBound > y.upBound + 1e-9:
                raise Infeasible(f"street_i{i}")


CORE_FAMILIES = (
    eq12_mode_selection,
    eq13_maneuver_transitions,
    eq14_lti_dynamics,
    eq23_30_climb,
    eq27_speed_max,
    eq28_command_bound,
    eq29_speed_min,
    eq31_32_acceleration,
    eq34_entry_speed,
    eq35_entry_steady,
    eq36_obstacles,
    eq37_38_maneuver_paths,
    street_walls,
)


def build_core(f: Formulation, families: Sequence = CORE_FAMILIES) -> Formulation:
    """Add every constraint family of eq. (40) (the objective is the strategy's)."""
    for family in families:
        family(f)
    return f
