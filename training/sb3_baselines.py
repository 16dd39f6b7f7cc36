"""Off-the-shelf baselines: stable-baselines3's PPO and SAC on the flat Box action, and
sb3-contrib's MaskablePPO on a discrete action.

None accepts the hybrid ``Dict`` action. PPO and SAC act on
:class:`~ltima_gym.wrappers.FlatBoxAction`'s ``Box(-1, 1, (P + 1 + D,))``: preferences over
"fly the mode" and the maneuvers (the argmax is the choice; a maneuver the state does not allow
is rejected by the env, which then flies the mode) and the command in units of ``v_max``.
MaskablePPO (``maskppo``) acts on :class:`~ltima_gym.wrappers.DiscreteAction`'s
``Discrete(K + P)``: K fixed velocity commands (hover and 4 speeds x 16 headings) and the
maneuvers, the ones the state does not allow masked out. All step the compiled vector env
through :class:`~training.sb3_vec.LTIMAVecEnv`, with SB3's ``VecNormalize`` (observations and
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

from ltima_gym.wrappers import discrete_masks, discrete_to_hybrid, flat_to_hybrid
from training.policies import env_spec, observation_masks, require_same_env
from training.curves import ValidationLog
from training.hyperparams import require_positive
from training.suites import check_seeds

__all__ = ["ALGOS", "SB3Args", "SB3Policy", "train_sb3", "load_sb3_policy", "SIDECAR_FORMAT"]

ALGOS = ("ppo", "sac", "maskppo")
SIDECAR_FORMAT = "ltima-sb3/1"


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
    """Keyword arguments of the SB3 algorithm (``n_steps``, ``batch_size``, ``learning_rate``...)."""
    torch_threads: int = 1


def _classes(algo: str):
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {ALGOS}")
    if algo == "maskppo":
        from sb3_contrib import MaskablePPO

        return MaskablePPO
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[algo]


class SB3Policy:
    """A trained SB3 model acting on raw observations (normalised inside, as in training)."""

    def __init__(self, model: Any, sidecar: dict[str, Any], path: str | None = None) -> None:
        self.model, self.path = model, path
        self.spec, self.algo = sidecar["env_spec"], sidecar["algo"]
        self.kind = self.algo
        self.obs_mean = np.asarray(sidecar["obs_mean"], dtype=np.float32)
        self.obs_std = np.sqrt(np.asarray(sidecar["obs_var"], dtype=np.float32) + 1e-8)
        self.clip = float(sidecar["clip_obs"])
        self.n_choices = len(self.spec["choices"])
        self.v_max = float(self.spec["v_max"])
        self.table = (np.asarray(sidecar["commands"], dtype=float) if self.algo == "maskppo"
                      else None)
        self._checked: int | None = None

    def reset(self) -> None:
        pass

    def predict(self, observations: np.ndarray, masks: np.ndarray | None = None,
                extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Choices ``(B,)`` and commands ``(B, D)`` [m/s]; a choice the mask forbids is flown
        as the mode, as the env does with a rejected maneuver."""
        obs = np.atleast_2d(np.asarray(observations, dtype=np.float32))
        if obs.shape[1] != self.spec["obs_size"]:
            raise ValueError(f"observations must have {self.spec['obs_size']} entries, got "
                             f"{obs.shape[1]}")
        if masks is None:
            masks = observation_masks(obs, self.spec)
        x = np.clip((obs - self.obs_mean) / self.obs_std, -self.clip, self.clip)
        if self.table is not None:  # MaskablePPO: the commands, and the allowed maneuvers
            action, _ = self.model.predict(x, deterministic=True,
                                           action_masks=discrete_masks(masks, len(self.table)))
            choice, command = discrete_to_hybrid(action, self.table)
            return choice, command.astype(np.float32)
        action, _ = self.model.predict(x, deterministic=True)
        choice, command = flat_to_hybrid(action, self.n_choices, self.v_max)
        choice = np.where(np.atleast_2d(masks)[np.arange(len(choice)), choice], choice, 0)
        return choice, command.astype(np.float32)

    def act(self, observation: np.ndarray, env: Any = None) -> dict[str, Any]:
        if env is not None:
            env = env.unwrapped if hasattr(env, "unwrapped") else env
            if self._checked != id(env):  # once per env, not at every step
                require_same_env(self.spec, env_spec(env), f"policy {self.path}")
                self._checked = id(env)
            masks = env.action_masks()[None]
        else:
            masks = None
        choice, command = self.predict(observation, masks)
        return {"maneuver": int(choice[0]), "velocity": command[0]}


def _sidecar_path(path: Path) -> Path:
    return path.with_suffix(".json")


def load_sb3_policy(path: str | Path, algo: str | None = None) -> SB3Policy:
    """Load ``path`` (an SB3 ``.zip`` with its ``.json`` sidecar); ``algo`` checks its kind."""
    path = Path(path)
    side = _sidecar_path(path)
    if not path.is_file() or not side.is_file():
        raise ValueError(f"{path} is not an SB3 checkpoint of this project (it needs the .zip "
                         f"and its {side.name} sidecar)")
    meta = json.loads(side.read_text())
    if meta.get("format") != SIDECAR_FORMAT:
        raise ValueError(f"{side} is not a {SIDECAR_FORMAT} sidecar")
    if algo is not None and meta["algo"] != algo:
        raise ValueError(f"{path} is a {meta['algo']} checkpoint, not {algo}")
    model = _classes(meta["algo"]).load(str(path), device="cpu")
    return SB3Policy(model, meta, str(path))


def _save(model: Any, norm: Any, path: Path, args: SB3Args, spec: dict[str, Any],
          steps: int) -> Path:
    model.save(str(path))
    _sidecar_path(path).write_text(json.dumps({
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

    from training.bc import run_dir
    from training.evaluate import validate
    from training.hppo import registered_spec
    from training.sb3_vec import LTIMAVecEnv

    cls = _classes(args.algo)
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
        meta = json.loads(_sidecar_path(last).read_text())
        if meta["algo"] != args.algo or meta["args"]["env"] != args.env:
            raise ValueError(f"{run} holds a {meta['algo']} run of {meta['args']['env']}, not "
                             f"{args.algo} on {args.env}")
        norm = VecNormalize(vec, gamma=args.params.get("gamma", 0.99))
        norm.obs_rms.mean = np.asarray(meta["obs_mean"])
        norm.obs_rms.var = np.asarray(meta["obs_var"])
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
