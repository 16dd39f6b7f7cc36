"""CBC through its command line, as a backend of :func:`ltima.experts.solvers.solve`.

Two builds, picked by name:

* ``cbc``: the CBC 2.10.3 binary PuLP bundles (``PULP_CBC_CMD``; deprecated by PuLP 3.3 and
  gone in PuLP 4, hence ``pulp<4``);
* ``cbc-current``: a current CBC from the ``cbcbox`` wheel (``pip install 'ltima-gym[cbc]'``,
  which PuLP names as ``pulp[cbc]``).

PuLP writes the model (MPS) and reads the solution; the binary runs here in a subprocess so
that its time limit is hard: CBC's own ``-sec`` is not (a 1 s limit overran by 9 s on a paper
scenario), so the process is killed at :data:`KILL_FACTOR` times the limit and the solve
reported as stopped by the clock. CBC's final report gives the bound, the gap and the nodes.
"""

from __future__ import annotations

import contextlib
import functools
import math
import re
import subprocess
import tempfile
import time
import warnings
from collections.abc import Mapping
from pathlib import Path

import pulp

from ltima.experts.outcome import Outcome, model_violation, relative_gap, set_warm_start

__all__ = ["CBC_BACKENDS", "KILL_FACTOR", "cbc_binary", "cbc_version", "run_cbc"]

CBC_BACKENDS = ("cbc", "cbc-current")
KILL_FACTOR = 1.2
"""A CBC process still running at this multiple of its time limit is killed."""


def cbc_binary(backend: str) -> str:
    """The binary of ``backend``; a clear error naming what to install when it is missing."""
    if backend == "cbc":
        with warnings.catch_warnings():  # PuLP 3.3 deprecates its bundled CBC (see FACTS)
            warnings.simplefilter("ignore", DeprecationWarning)
            path = getattr(pulp, "PULP_CBC_CMD", None)
            found = path().path if path is not None else None
        if not found or not Path(found).is_file():
            raise ValueError("solver backend 'cbc' is PuLP's bundled CBC, which this PuLP does "
                             "not ship (PuLP 4 dropped it); install 'pulp>=3.3.1,<4' or use "
                             "'cbc-current' (pip install 'ltima-gym[cbc]')")
        return str(found)
    if backend == "cbc-current":
        try:
            import cbcbox
        except ImportError:
            raise ValueError("solver backend 'cbc-current' needs the current CBC build: "
                             "pip install 'ltima-gym[cbc]' (the cbcbox wheel)") from None
        return str(cbcbox.cbc_bin_path())
    raise ValueError(f"unknown CBC backend {backend!r}; choose one of {CBC_BACKENDS}")


@functools.cache
def cbc_version(backend: str) -> str:
    """``"2.10.3"``, ``"devel (git:4e30be6)"``: what the binary says of itself."""
    out = subprocess.run([cbc_binary(backend), "-quit"], capture_output=True, text=True,
                         timeout=30).stdout
    m = re.search(r"Version:\s*(\S+)", out) or re.search(r"CBC\s+(\S+(?:\s+\([^)]*\))?)", out)
    return m.group(1) if m else "unknown"


def _report(log: str) -> dict[str, float]:
    """CBC's final report: objective, lower bound, gap, enumerated nodes (what it printed)."""
    keys = {"Objective value": "objective", "Lower bound": "bound", "Gap": "gap",
            "Enumerated nodes": "nodes"}
    out: dict[str, float] = {}
    for label, key in keys.items():
        m = re.search(rf"^{label}:\s*(\S+)", log, re.MULTILINE)
        if m:
            with contextlib.suppress(ValueError):  # e.g. "Gap: infinity" is not reported
                out[key] = float(m.group(1))
    return out


def run_cbc(prob: pulp.LpProblem, backend: str, time_limit: float | None, mip_gap: float,
            warm_start: Mapping[str, float] | None, threads: int, node_limit: int | None
            ) -> Outcome:
    """Solve ``prob`` (a minimisation) with CBC ``backend``; variable values are set where a
    solution exists. Never runs past :data:`KILL_FACTOR` times ``time_limit``."""
    path = cbc_binary(backend)
    helper = pulp.COIN_CMD(path=path, msg=False)
    with tempfile.TemporaryDirectory(prefix="ltima-cbc-") as tmp:
        mps, sol, mst = (str(Path(tmp) / f"model.{ext}") for ext in ("mps", "sol", "mst"))
        vs, vnames, cnames, _ = prob.writeMPS(mps, rename=1)
        args = [path, mps]
        if prob.sense == pulp.LpMaximize:
            args.append("-max")
        if warm_start:
            set_warm_start(prob, warm_start)
            helper.writesol(mst, prob, vs, vnames, cnames)
            args += ["-mips", mst]
        if time_limit is not None:
            args += ["-sec", f"{time_limit:g}"]
        args += ["-ratio", f"{mip_gap:g}", "-threads", str(int(threads))]
        if node_limit is not None:
            args += ["-maxNodes", str(int(node_limit))]
        args += ["-solve", "-printingOptions", "all", "-solution", sol]
        kill = None if time_limit is None else KILL_FACTOR * time_limit + 0.05
        t0 = time.perf_counter()
        try:
            done = subprocess.run(args, capture_output=True, text=True, timeout=kill,
                                  stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            return Outcome("no_solution", stopped_by="time",
                           message=f"CBC killed at {kill:.2f} s, {KILL_FACTOR:g}x its "
                                   f"{time_limit:g} s limit (it did not stop by itself)")
        if done.returncode != 0 or not Path(sol).is_file():
            return Outcome("error", message=f"CBC exited with {done.returncode} and no "
                                            f"solution file: {done.stdout[-300:]!r}")
        status, values, _, _, _, sol_status = helper.readsol_MPS(sol, prob, vs, vnames, cnames)
    elapsed = time.perf_counter() - t0
    prob.assignVarsVals(values)
    prob.assignStatus(status, sol_status)
    timed_out = time_limit is not None and elapsed >= time_limit
    return _outcome(prob, done.stdout, time_limit, node_limit, timed_out)


def _outcome(prob: pulp.LpProblem, log: str, time_limit: float | None,
             node_limit: int | None, timed_out: bool) -> Outcome:
    report = _report(log)
    nodes = int(report.get("nodes", 0))
    sol = prob.sol_status
    result = re.search(r"^Result - (.*)$", log, re.MULTILINE)
    said = result.group(1).strip() if result else pulp.LpStatus[prob.status]
    stopped_by = None
    if timed_out or "time" in said.lower():
        stopped_by = "time"
    elif "node" in said.lower() or (node_limit is not None and nodes >= node_limit):
        stopped_by = "nodes"
    if sol == pulp.LpSolutionOptimal and stopped_by is None:
        status = "optimal"
    elif sol in (pulp.LpSolutionIntegerFeasible, pulp.LpSolutionOptimal):
        status = "feasible"
    elif sol == pulp.LpSolutionInfeasible or prob.status == pulp.LpStatusInfeasible:
        status = "infeasible"
    else:
        status = "no_solution"
    if status == "infeasible" and stopped_by == "time":
        # CBC cut short by its time limit can say "Integer infeasible" of a feasible model
        # (its preprocessing's cut generators stopped early): that is no proof
        return Outcome("no_solution", nodes=nodes, stopped_by="time",
                       message=f"CBC stopped at its {time_limit:g} s time limit (it said "
                               f"'infeasible', which a time-limited CBC also says of "
                               f"feasible models)")
    if status == "infeasible" and stopped_by is not None:
        status = "no_solution"
    violation = model_violation(prob) if status in ("optimal", "feasible") else 0.0
    if violation > 1e-5:  # never a wrong plan (the bundled CBC has returned wrong "optimal"s)
        return Outcome("error", nodes=nodes, message=f"CBC returned a point that violates "
                                                     f"the model by {violation:.1e}")
    bound = report.get("bound")
    if status == "optimal" and bound is None:
        bound = report.get("objective")
    if bound is not None:  # CBC reports the objective without its constant (MPS has none)
        bound += float(prob.objective.constant)
    if bound is not None and not math.isfinite(bound):
        bound = None
    objective = float(pulp.value(prob.objective)) if status in ("optimal", "feasible") else None
    gap = relative_gap(objective, bound)
    if prob.sense == pulp.LpMaximize:
        bound = None
    return Outcome(status, objective, gap, said, bound, nodes, stopped_by)
