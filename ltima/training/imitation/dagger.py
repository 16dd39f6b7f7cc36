"""DAgger (Ross, Gordon and Bagnell 2011) with the MILP expert as the labeller.

Round 0 is behaviour cloning on the expert's demonstrations. Round ``i = 1 .. R``: fly the
current policy on fresh training streets, flying the expert's label instead with probability
``beta_i = beta0 * (1 - i / R)`` (falling linearly to 0, the ``imitation`` library's schedule);
label every visited state with the expert (``MILPExpert.decide`` plans from any state; a state
labelled before is not solved again); aggregate every round's data; retrain. Each round's
policy is scored on validation streets (never held-out ones) and the best is kept.

A run folder holds ``round-<i>/`` (that round's dataset, resumable), ``policy-<i>.pt``,
``validation.json`` and ``policy.pt`` (the best round). Re-running with the same folder resumes
after the last round it finished.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ltima.training.common.dataset import load_dataset, read_manifest
from ltima.training.common.runs import jsonable, run_dir
from ltima.training.evaluation.evaluate import validate
from ltima.training.imitation.bc import BCArgs, fit
from ltima.training.imitation.demos import generate, train_cases
from ltima.training.policies.learned import load_policy, save_policy

__all__ = ["DAggerArgs", "train_dagger", "beta_schedule"]


@dataclass
class DAggerArgs:
    demos: Sequence[str] = ("data/demos",)
    """The expert's demonstrations (round 0)."""
    out: str = "runs"
    run: str | None = None
    """An existing run folder to resume; default a new ``runs/dagger__<seed>__<time>``."""
    seed: int = 0
    rounds: int = 4
    episodes_per_round: int = 120
    first_seed: int = 500_000
    """Training seeds of round i are ``first_seed + (i - 1) * episodes_per_round ...``."""
    beta0: float = 0.5
    hard_fraction: float = 0.5
    """Fraction of each round's streets drawn by ``hard_street`` (the rest by ``random_street``)."""
    workers: int = 2
    ray: str | None = None
    validation_episodes: int = 100
    bc: BCArgs = field(default_factory=BCArgs)


def beta_schedule(round_: int, rounds: int, beta0: float) -> float:
    """Probability of flying the expert's label in DAgger round ``round_`` (1-based)."""
    return max(0.0, beta0 * (1.0 - round_ / rounds))


_RESUMABLE = ("run", "out", "workers", "ray", "rounds")
"""DAgger arguments a resumed run may change (more rounds follow the new beta schedule)."""


def _require_same_run(old: dict[str, Any], new: dict[str, Any], run: Path) -> None:
    """Refuse to resume ``run`` with other arguments than it was made with (other than
    :data:`_RESUMABLE`): a round's streets and labels depend on them, and a resumed round would
    silently gain episodes of another recipe."""
    # the nested BC arguments are compared field by field ("bc.mirror")
    def flat(d: dict[str, Any]) -> dict[str, Any]:
        return {f"{k}.{j}" if isinstance(v, dict) else k: w for k, v in d.items()
                for j, w in (v.items() if isinstance(v, dict) else [(None, v)])}

    old, new = flat(old), flat(new)
    for key in sorted(set(old) | set(new)):
        if key not in _RESUMABLE and old.get(key) != new.get(key):
            raise ValueError(f"{run} was made with {key} = {old.get(key)!r}, not "
                             f"{new.get(key)!r}; resume it with the same arguments (only "
                             f"{', '.join(_RESUMABLE)} may change) or start a new run")


def train_dagger(args: DAggerArgs) -> Path:
    """Run (or resume) DAgger; returns the best round's checkpoint path."""
    from torch.utils.tensorboard import SummaryWriter

    run = Path(args.run) if args.run else run_dir("dagger", args.seed, args.out)
    run.mkdir(parents=True, exist_ok=True)
    new = jsonable(dataclasses.asdict(args))
    if (run / "args.json").is_file():
        _require_same_run(json.loads((run / "args.json").read_text()), new, run)
    (run / "args.json").write_text(json.dumps(new, indent=1))
    vpath = run / "validation.json"
    scores: dict[str, Any] = json.loads(vpath.read_text()) if vpath.is_file() else {}
    roots: list[str] = [str(p) for p in args.demos]
    manifest = read_manifest(roots[0])
    env_kwargs = manifest.get("env_kwargs", {})  # the learner observes what the demos recorded
    label_margin = manifest["expert_config"].get("label_margin", 0.0)  # and is labelled alike
    bc = dataclasses.replace(args.bc, seed=args.seed)
    with SummaryWriter(str(run / "tb")) as writer:
        for i in range(args.rounds + 1):
            ckpt = run / f"policy-{i}.pt"
            if i > 0:
                beta = beta_schedule(i, args.rounds, args.beta0)
                start = args.first_seed + (i - 1) * args.episodes_per_round
                n_hard = int(round(args.hard_fraction * args.episodes_per_round))
                cases = (train_cases(args.episodes_per_round - n_hard, start, "street")
                         + train_cases(n_hard, start, "hard"))
                counts = generate(run / f"round-{i}", cases, source=f"dagger-r{i}",
                                  learner=str(run / f"policy-{i - 1}.pt"), beta=beta,
                                  workers=args.workers, ray_address=args.ray,
                                  label_roots=roots[1:], progress=False,
                                  env_kwargs=env_kwargs, label_margin=label_margin)
                roots.append(str(run / f"round-{i}"))
                writer.add_scalar("dagger/beta", beta, i)
                writer.add_scalar("dagger/labels_added", counts["steps"], i)
            if not ckpt.is_file():
                data = load_dataset(roots)
                policy, info = fit(data, bc, data.manifest["env_spec"], "dagger")
                policy.meta["round"] = i
                policy.meta["datasets"] = roots
                save_policy(policy, ckpt)
                writer.add_scalar("dagger/rows", len(data), i)
            if str(i) not in scores:
                scores[str(i)] = validate(ckpt, args.validation_episodes, args.workers,
                                          args.hard_fraction)
                vpath.write_text(json.dumps(scores, indent=1))
            for k, v in scores[str(i)].items():
                writer.add_scalar(f"dagger/validation_{k}", v, i)
    best = max(scores, key=lambda k: (scores[k]["success"], scores[k]["mean_return"]))
    policy = load_policy(run / f"policy-{best}.pt")
    policy.kind = "dagger"
    policy.meta["best_round"] = int(best)
    return save_policy(policy, run / "policy.pt")
