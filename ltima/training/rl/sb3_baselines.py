"""Off-the-shelf baselines: stable-baselines3's PPO and SAC on the flat Box action, and
sb3-contrib's MaskablePPO on a discrete action.

None accepts the hybrid ``Dict`` action. PPO and SAC act on
:class:`~ltima_gym.wrappers.FlatBoxAction`'s ``Box(-1, 1, (P + 1 + D,))``: preferences over
"fly the mode" and the maneuvers (the argmax is the choice; a maneuver the state does not allow
is rejected by the env, which then flies the mode) and the command in units of ``v_max``.
MaskablePPO (``maskppo``) acts on :class:`~ltima_gym.wrappers.DiscreteAction`'s
``Discrete(K + P)``: K fixed velocity commands (hover and 4 speeds x 16 headings) and the
maneuvers, the ones the state does not allow masked out. All step the compiled vector env
through :class:`~ltima.training.rl.sb3_vec.LTIMAVecEnv`, with SB3's ``VecNormalize`` (observations
and
returns, as the RL Zoo does for continuous control).

A run folder ``runs/<algo>__<seed>__<time>/`` holds TensorBoard logs, ``curve.csv``
(validation success and collision rate against environment steps and wall time),
``policy.zip`` (the best validation checkpoint: highest success minus collision rate),
``last.zip`` (for resuming: re-running with ``run=`` continues to ``steps``), each with a
``.json`` sidecar (``ltima-sb3/1``: the algorithm, the env spec and the observation
normalisation). :func:`load_sb3_policy` (and so ``ltima evaluate --policy PATH.zip``) flies a
checkpoint with the same interface as every other policy.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ltima.training.common.hyperparams import require_positive
from ltima.training.common.runs import ValidationLog
from ltima.training.common.suites import check_seeds
from ltima.training.policies.sb3 import SIDECAR_FORMAT, sb3_class, sidecar_path

__all__ = ["SB3Args", "train_sb3"]


@dataclass
class SB3Args:
    algo: str = "ppo"
    env: str = "ltima/RandomStreet-v0"
    steps: int = 1_000_000
    seed: int = 0
    num_envs: int = 32
    eval_every: int = 51_200
    """Environment steps between validations (and checkpoints)."""
    eval_episodes: int = 60
    out: str = "runs"
    run: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the SB3 algorithm (``n_steps``, ``batch_size``,
    ``learning_rate``...)."""
    torch_threads: int = 1



def _save(model: Any, norm: Any, path: Path, args: SB3Args, spec: dict[str, Any],
          steps: int) -> Path:
    model.save(str(path))
    sidecar_path(path).write_text(json.dumps({
        "format": SIDECAR_FORMAT, "algo": args.algo, "env_spec": spec,
        "obs_mean": norm.obs_rms.mean.tolist(), "obs_var": norm.obs_rms.var.tolist(),
        "clip_obs": float(norm.clip_obs), "global_step": int(steps),
        "commands": None if norm.venv.table is None else norm.venv.table.tolist(),
        "args": dataclasses.asdict(args)}, indent=1))
    return path


def train_sb3(args: SB3Args) -> Path:
    """Train (or resume) ``args.algo``; returns the best validation checkpoint's path."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from ltima.training.common.envs import registered_spec
    from ltima.training.common.runs import run_dir
    from ltima.training.evaluation.evaluate import validate
    from ltima.training.rl.sb3_vec import LTIMAVecEnv

    cls = sb3_class(args.algo)
    check_seeds([args.seed], "train")
    require_positive(args, ("steps", "num_envs", "eval_every", "eval_episodes"))
    gspec = registered_spec(args.env)  # (refuses an unknown id)
    torch.set_num_threads(args.torch_threads)
    vec = LTIMAVecEnv(args.num_envs, dict(gspec.kwargs), gspec.max_episode_steps,
                      action="discrete" if args.algo == "maskppo" else "box")
    spec = vec.env_spec
    vec.seed(args.seed)
    run = Path(args.run) if args.run else run_dir(args.algo, args.seed, args.out)
    run.mkdir(parents=True, exist_ok=True)
    last = run / "last.zip"
    if last.is_file():
        meta = json.loads(sidecar_path(last).read_text())
        if meta["algo"] != args.algo or meta["args"]["env"] != args.env:
            raise ValueError(f"{run} holds a {meta['algo']} run of {meta['args']['env']}, not "
                             f"{args.algo} on {args.env}")
        norm = VecNormalize(vec, gamma=args.params.get("gamma", 0.99))
        norm.obs_rms.mean = np.asarray(meta["obs_mean"])  # type: ignore[attr-defined]
        norm.obs_rms.var = np.asarray(meta["obs_var"])  # type: ignore[attr-defined]
        model = cls.load(str(last), env=norm, device="cpu")
        done_steps = int(meta["global_step"])
    else:
        norm = VecNormalize(vec, gamma=args.params.get("gamma", 0.99))
        try:
            model = cls("MlpPolicy", norm, seed=args.seed, verbose=0, device="cpu",
                        tensorboard_log=str(run), **args.params)
        except TypeError as err:
            raise ValueError(f"{args.algo}: {err} (params are keyword arguments of SB3's "
                             f"{cls.__name__})") from None
        done_steps = 0
    (run / "args.json").write_text(json.dumps(dataclasses.asdict(args), indent=2))
    log = ValidationLog(run)
    t0 = time.perf_counter()

    class Validate(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = done_steps + args.eval_every
            self.finished = False

        def _on_step(self) -> bool:
            steps = done_steps + self.num_timesteps - self._start
            # the last validation once: SB3 may step past the budget to finish its rollout
            if not self.finished and (steps >= self.next or steps >= args.steps):
                self.next += args.eval_every
                self.finished = steps >= args.steps
                path = _save(self.model, norm, last, args, spec, steps)
                val = validate(path, args.eval_episodes)
                for k, v in val.items():
                    self.logger.record(f"validation/{k}", v)
                if log.record(steps, time.perf_counter() - t0, val, path):
                    _save(self.model, norm, run / "policy.zip", args, spec, steps)
            return True

        def _on_training_start(self) -> None:
            self._start = self.num_timesteps

    remaining = args.steps - done_steps
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=Validate(),
                    reset_num_timesteps=done_steps == 0, tb_log_name=args.algo)
    return run / "policy.zip"
