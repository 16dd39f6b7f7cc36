# ruff: noqa: E501  (a table of exact source snippets, one per line)
"""Hand-made mutants of the code behind the README's claims: each must be killed by the tests
that guard it (a test suite that passes on a mutant cannot fail where it should).

    .venv/bin/python .ci/mutants.py [NAME-PART ...]

Each mutant replaces one exact snippet of one source file, runs its tests, and puts the file
back; the exit status is the number of mutants that survived."""
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
MUTANTS = [
 ("score: expert's mean instead of random's", "ltima/training/evaluation/evaluate.py",
  '"score": {"value": float(100 * (ret.mean() - r_rnd.mean()) / span)', '"score": {"value": float(100 * (np.median(ret) - r_rnd.mean()) / span)',
  "tests/training/evaluation/test_score.py"),
 ("score: per-case normalisation dropped", "ltima/training/evaluation/evaluate.py",
  "return float(100 * (ret[idx].mean() - r_rnd[idx].mean()) / s) if s else math.nan", "return float(100 * (ret[idx].mean() - r_rnd[idx].mean()) / span) if s else math.nan",
  "tests/training/evaluation/test_score.py"),
 ("regret inverted", "ltima/training/evaluation/stats.py", "r = [t / ref - 1.0 for k, t in times.items()", "r = [ref / t - 1.0 for k, t in times.items()",
  "tests/training/evaluation/test_score.py"),
 ("Wilson half-width halved", "ltima/training/evaluation/stats.py", "return (max(0.0, centre - half), min(1.0, centre + half))", "return (max(0.0, centre - 0.5 * half), min(1.0, centre + half))",
  "tests/training/evaluation/test_stats.py"),
 ("agreement: every step contested", "ltima/training/evaluation/evaluate.py", "man, contested = target > 0, masks.sum(axis=1) > 1", "man, contested = target > 0, masks.sum(axis=1) >= 1",
  "tests/training/evaluation/test_score.py"),
 ("radial clip removed", "ltima_gym/kernel.py", "    if norm > v_max:\n        cx, cy = cx * v_max / norm, cy * v_max / norm", "    if norm > 1e9:\n        cx, cy = cx * v_max / norm, cy * v_max / norm",
  "tests/ltima_gym/test_modes.py"),
 ("radial clip per axis", "ltima_gym/kernel.py", "    if norm > v_max:\n        cx, cy = cx * v_max / norm, cy * v_max / norm", "    if norm > v_max:\n        cx, cy = min(max(cx, -v_max), v_max), min(max(cy, -v_max), v_max)",
  "tests/ltima_gym/test_modes.py"),
 ("arrival tolerance 1 m", "ltima_gym/world.py", "scalars[k.W_GOAL_R2] = (self.goal_radius + CONTACT_TOLERANCE) ** 2", "scalars[k.W_GOAL_R2] = (self.goal_radius + 1.0) ** 2",
  "tests/ltima_gym/test_env.py tests/experts/test_cost_to_go.py"),
 ("MILP arrival inset 0.2 m", "ltima/experts/strategies.py", "ARRIVAL_INSET = 1e-4", "ARRIVAL_INSET = 0.2",
  "tests/experts/test_milp.py"),
 ("obstacle rows: one end beyond the face", "ltima/experts/obstacles.py", "        for e, point in enumerate(points):\n            f.add_relaxed(", "        for e, point in enumerate(points[:1]):\n            f.add_relaxed(",
  "tests/experts/test_milp.py"),
 ("obstacle rows: box shrunk 0.5 m", "ltima/experts/obstacles.py", "        bound = float(lo[a]) if s < 0 else float(hi[a])\n        for e, point in enumerate(points):", "        bound = float(lo[a]) + 0.5 if s < 0 else float(hi[a]) - 0.5\n        for e, point in enumerate(points):",
  "tests/experts/test_milp.py"),
 ("eq. 16: obstacle rows after the arrival", "ltima/experts/milp.py", "        return self.arrived.get(i, 0.0)", "        return 0.0",
  "tests/experts/test_terminal_cost.py tests/experts/test_lee.py"),
 ("terminal: no reach term", "ltima/experts/terminal.py", "    if dynamic and seeing:\n", "    if False:\n",
  "tests/experts/test_terminal_cost.py tests/experts/test_lee.py"),
 ("terminal: reach radius doubled", "ltima/experts/terminal.py", "    return r * (vehicle.dt * steps * (steps - 1) / 2.0 + beta * steps)", "    return 2 * r * (vehicle.dt * steps * (steps - 1) / 2.0 + beta * steps)",
  "tests/experts/test_terminal_cost.py"),
 ("MILP disc without its third bound", "ltima/experts/milp.py", "    return min(mode.a_min * shrink, beta * shrink - alpha,\n               math.sqrt(max((beta * shrink) ** 2 - alpha ** 2, 0.0)))", "    return min(mode.a_min * shrink, beta * shrink - alpha + 0.01)",
  "tests/experts/test_milp.py"),
 ("seams: no wall bridges", "ltima_gym/world.py", "            for i in np.flatnonzero(np.abs(face - wall) <= 2 * tol):", "            for i in np.flatnonzero(np.abs(face - wall) < 0):",
  "tests/ltima_gym/test_seams.py"),
 ("seams: no box bridges", "ltima_gym/world.py", "                if np.all(o_hi - o_lo > 2 * tol):", "                if np.all(o_hi - o_lo > 1e9):",
  "tests/ltima_gym/test_seams.py tests/experts/test_seams.py"),
 ("paper check: any reversal is a U-turn", "ltima/experts/paper.py", "U_TURN = 1.0\n", "U_TURN = 0.0\n",
  "tests/experts/test_expert.py"),
 ("paper check: times ignored", "ltima/experts/paper.py", "    ok = abs(t - paper) <= TIME_TOLERANCE\n", "    ok = True\n",
  "tests/experts/test_expert.py"),
 ("resume ignores the saved weights", "ltima/training/rl/hppo.py", "    agent.actor.load_state_dict(state[\"actor\"])\n", "",
  "tests/training/rl/test_hppo.py"),
 ("shaping has no effect", "ltima/training/rl/hppo.py", "            reward = reward + shaping_reward(ro.phi, phi_next, terminated, args.gamma)", "            reward = reward + 0 * shaping_reward(ro.phi, phi_next, terminated, args.gamma)",
  "tests/training/rl/test_hppo.py"),
 ("reference: missing file is empty", "ltima/training/evaluation/reference.py", "    if not path.is_file():\n        raise ValueError(", "    if not path.is_file():\n        return {}\n        raise ValueError(",
  "tests/training/evaluation/test_reference.py"),
 ("registry: class import path not instantiated", "ltima/training/policies/registry.py", "    if isinstance(obj, type) or (not hasattr(obj, \"act\") and callable(obj)):", "    if not hasattr(obj, \"act\") and callable(obj):",
  "tests/training/policies/test_registry.py"),
 ("budget: node limit not passed to HiGHS", "ltima/experts/solvers.py", "        h.setOptionValue(\"mip_max_nodes\", int(node_limit))", "        pass",
  "tests/experts/test_budget.py"),
 ("budget: lazy rounds' bound not kept", "ltima/experts/strategies.py", "            bound = result.bound if bound is None else max(bound, result.bound)", "            bound = None",
  "tests/experts/test_budget.py"),
 ("CBC: never killed", "ltima/experts/cbc.py", "        kill = None if time_limit is None else KILL_FACTOR * time_limit + 0.05", "        kill = None",
  "tests/experts/test_cbc.py"),
 ("CBC: bound without the objective's constant", "ltima/experts/cbc.py", "        bound += float(prob.objective.constant)", "        bound += 0.0",
  "tests/experts/test_cbc.py"),
 ("CBC: answer not checked", "ltima/experts/cbc.py", "    if violation > 1e-5:  # never a wrong plan", "    if violation > 1e9:  # never a wrong plan",
  "tests/experts/test_cbc.py"),
 ("corridor head: the tolerance kept as room", "ltima/training/policies/corridor.py", "np.maximum(near - CONTACT_TOLERANCE, 0.0)", "np.maximum(near, 0.0)",
  "tests/training/policies/test_corridor.py tests/training/policies/test_promoted.py"),
 ("strategy repair: an uncertified plan flown", "ltima/training/policies/strategy.py", "            if plan.ok and plan.objective is not None and plan.objective < than - 1e-6:", "            if plan.objective is not None and plan.objective < than - 1e-6:",
  "tests/training/policies/test_strategy.py"),
 ("strategy: a costly first plan not checked", "ltima/training/policies/strategy.py", "            return rank > 0\n", "            return False\n",
  "tests/training/policies/test_strategy.py"),
 ("strategy bump: a costly bumped plan flown", "ltima/training/policies/strategy.py", "            if plan.ok and not (key in bumped and self._costly(vehicle, rank, plan)):", "            if plan.ok:",
  "tests/training/policies/test_strategy.py"),
 ("strategy bump: never tried", "ltima/training/policies/strategy.py", "            if later is not None and later not in tried:", "            if False:",
  "tests/training/policies/test_strategy.py"),
 ("aggregate: IQM trims a tenth", "ltima/training/evaluation/aggregate.py", "cut = int(0.25 * flat.size)", "cut = int(0.1 * flat.size)",
  "tests/training/evaluation/test_aggregate.py"),
 ("aggregate: bootstrap across cases", "ltima/training/evaluation/aggregate.py", "return scores[rng.integers(0, runs, (runs, cases)), np.arange(cases)]", "return scores[rng.integers(0, runs, (runs, cases)), rng.integers(0, cases, cases)]",
  "tests/training/evaluation/test_aggregate.py"),
]
only = sys.argv[1:]
rows = []
for name, path, old, new, tests in MUTANTS:
    if only and not any(o in name for o in only):
        continue
    p = ROOT / path
    src = p.read_text()
    if src.count(old) != 1:
        sys.exit(f"mutant {name!r}: its snippet occurs {src.count(old)} times in {path}, not once")
    p.write_text(src.replace(old, new))
    try:
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests.split()],
                           cwd=ROOT, capture_output=True, text=True, timeout=900)
        killed = r.returncode != 0
    finally:
        p.write_text(src)
    rows.append((name, "killed" if killed else "SURVIVED"))
    print(f"{name}: {'killed' if killed else 'SURVIVED'}", flush=True)
survived = [n for n, r in rows if r != "killed"]
print(f"{len(rows) - len(survived)} of {len(rows)} mutants killed"
      + (f"; survived: {survived}" if survived else ""))
sys.exit(len(survived))
