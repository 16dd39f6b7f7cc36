"""``ltima evaluate``, ``ltima demos`` and ``ltima train``: the learning layer's commands."""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from pathlib import Path

from ltima.argtypes import fraction, number, positive, seed

__all__ = ["add_commands", "cmd_evaluate"]




def cmd_evaluate(args: argparse.Namespace) -> int:
    from ltima.training.evaluation.evaluate import evaluate
    from ltima.training.evaluation.report import markdown_table, policy_label, write_report

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; name a folder for the evaluation")
    from ltima.training.policies.registry import shipped_policies

    policies = args.policy if args.policy else shipped_policies()
    evaluation = evaluate(policies, args.suite, args.episodes, args.workers,
                          progress=not args.quiet, ray_address=args.ray)
    command = "ltima " + shlex.join(args.argv)
    paths = write_report(evaluation, out, command)
    print(markdown_table(evaluation))
    print(f"wrote {', '.join(str(p) for p in paths)}")
    for name, m in evaluation["policies"].items():
        if m.get("backstops"):  # the work budget should end every solve, not the clock
            print(f"ltima: {policy_label(name)}: the wall-clock backstop cut {m['backstops']} "
                  f"MILP decision(s) short; those may differ on another machine or load",
                  file=sys.stderr)
    failed = [r.case for r in evaluation["results"]["milp"] if not r.success]
    if failed:
        print(f"ltima: the MILP expert did not arrive safely on {len(failed)} case(s): "
              f"{', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def cmd_aggregate(args: argparse.Namespace) -> int:
    from ltima.training.evaluation.report import write_json
    from ltima.training.evaluation.runs import evaluate_entries, load_entries, parse_entry

    entries = load_entries(args.entries) if args.entries else {}
    for text in args.entry or ():
        name, entry = parse_entry(text)
        entries[name] = entry
    if not entries:
        raise ValueError("name the entries: --entries FILE.yml or --entry NAME=SPEC[,SPEC...]")
    data = evaluate_entries(entries, args.suite, args.workers, progress=not args.quiet,
                            reps=args.reps, baseline=args.baseline)
    data["command"] = "ltima " + shlex.join(args.argv)
    path = write_json(data, args.out)
    for name, m in data["aggregate"]["methods"].items():
        print(f"{name}: {m['runs']} run(s), IQM {m['iqm']['value']:.3f} "
              f"[{m['iqm']['ci95'][0]:.3f}, {m['iqm']['ci95'][1]:.3f}], optimality gap "
              f"{m['optimality_gap']['value']:.3f}")
    print(f"wrote {path}")
    return 0


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from ltima.training.evaluation.leaderboard import render, save_intervals, save_profiles
    from ltima.training.evaluation.runs import load_runs

    data = load_runs(args.runs)
    text = render(data, args.runs) + "\n"
    out = Path(args.out)
    if args.check:
        if not out.is_file() or out.read_text() != text:
            print(f"ltima: {out} is not what {args.runs} generates: run ltima leaderboard "
                  f"--runs {args.runs} --out {out}", file=sys.stderr)
            return 1
        return 0
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    figures = [save_intervals(data, Path(args.runs).with_name("aggregates.png")),
               save_profiles(data, Path(args.runs).with_name("profiles.png"))]
    print(f"wrote {out}, {', '.join(map(str, figures))}")
    return 0


def cmd_demos(args: argparse.Namespace) -> int:
    from ltima.training.imitation.demos import generate, train_cases

    if args.suite != "train":
        raise ValueError(f"demonstrations are flown on the train suite only, got {args.suite!r}")
    env_kwargs = {"n_rays": args.rays, "ray_range": args.ray_range}
    if args.reobserve:
        from ltima.training.imitation.demos import reobserve

        n = reobserve(args.reobserve, args.out, env_kwargs, args.workers)
        print(f"{args.out}: {n} episodes of {args.reobserve} replayed with {args.rays} rays")
        return 0
    if args.beta < 1.0 and args.learner is None:
        raise ValueError("--beta below 1 flies a learner's actions: name it with --learner")
    source = "expert" if args.learner is None else f"learner-b{args.beta:g}"
    counts = generate(args.out, train_cases(args.episodes, args.first_seed, args.kind),
                      source=source, learner=args.learner, beta=args.beta,
                      workers=args.workers, ray_address=args.ray, progress=not args.quiet,
                      env_kwargs=env_kwargs, label_margin=args.label_margin,
                      strategies=args.strategies)
    print(f"{args.out}: {counts['written']} episodes written ({counts['steps']} labels, "
          f"{counts['failed_labels']} flagged as failed solves), {counts['skipped']} already there")
    if args.minari:
        from ltima.training.imitation.minari_export import export_minari

        ds = export_minari(args.out, args.minari)
        print(f"Minari dataset {args.minari}: {ds.total_episodes} episodes, {ds.total_steps} steps")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from ltima.training.imitation.bc import BCArgs, train_bc
    from ltima.training.imitation.dagger import DAggerArgs, train_dagger

    if args.algo == "hppo":
        return _train_hppo(args)
    if args.algo == "hsac":
        return _train_hsac(args)
    if args.algo in ("ppo", "sac", "maskppo"):
        return _train_sb3(args)
    if args.algo == "strategy":
        return _train_strategy(args)
    data = tuple(args.data or ["data/demos"])
    bc = BCArgs(data=data, out=args.out, seed=args.seed, epochs=args.epochs or BCArgs.epochs,
                features=tuple(args.features or ()), learner_weight=args.learner_weight,
                maneuver_weight=args.maneuver_weight, mirror=args.mirror,
                hidden=tuple(args.hidden or BCArgs.hidden))
    if args.algo == "bc":
        path = train_bc(bc)
    elif args.algo == "dagger":
        path = train_dagger(DAggerArgs(
            demos=data, out=args.out, run=args.run, seed=args.seed,
            rounds=args.rounds, episodes_per_round=args.episodes_per_round, beta0=args.beta0,
            hard_fraction=args.hard_fraction,
            workers=args.workers, ray=args.ray, bc=bc))
    else:  # argparse's choices make this unreachable
        raise ValueError(f"unknown algorithm {args.algo!r}")
    print(f"wrote {path}")
    return 0


def _train_strategy(args: argparse.Namespace) -> int:
    from ltima.training.imitation.strategy import StrategyArgs, train_strategy

    defaults = StrategyArgs()
    path = train_strategy(StrategyArgs(
        data=tuple(args.data or defaults.data), out=args.out, seed=args.seed,
        epochs=args.epochs if args.epochs is not None else defaults.epochs,
        hidden=tuple(args.hidden or defaults.hidden), workers=args.workers,
        top_k=args.top_k))
    print(f"wrote {path}")
    return 0


def _train_hppo(args: argparse.Namespace) -> int:
    from ltima.training.common.hyperparams import apply_hyperparams, load_hyperparams
    from ltima.training.common.paths import HYPERPARAMS_DIR
    from ltima.training.rl.hppo import HPPOArgs, train_hppo

    settings = load_hyperparams("hppo", args.env, args.hyperparams)
    hp = apply_hyperparams(HPPOArgs(env=args.env, out=args.out, run=args.run), settings,
                           str(args.hyperparams or HYPERPARAMS_DIR / "hppo.yml"))
    hp = dataclasses.replace(hp, seed=args.seed, init=args.init or hp.init,
                             steps=args.steps or hp.steps,
                             features=tuple(args.features or ()) or hp.features,
                             bc_data=tuple(args.data or ()) or hp.bc_data,
                             cost_limit=hp.cost_limit if args.cost_limit is None
                             else args.cost_limit)
    path = train_hppo(hp)
    print(f"wrote {path}")
    return 0


def _train_hsac(args: argparse.Namespace) -> int:
    from ltima.training.common.hyperparams import apply_hyperparams, load_hyperparams
    from ltima.training.common.paths import HYPERPARAMS_DIR
    from ltima.training.rl.hsac import HSACArgs, train_hsac

    for flag, value in (("--init", args.init), ("--cost-limit", args.cost_limit),
                        ("--data", args.data)):
        if value is not None:
            raise ValueError(f"{flag} is an option of the hybrid PPO (hppo), not of hsac "
                             f"(which trains from scratch)")
    settings = load_hyperparams("hsac", args.env, args.hyperparams)
    hp = apply_hyperparams(HSACArgs(env=args.env, out=args.out, run=args.run), settings,
                           str(args.hyperparams or HYPERPARAMS_DIR / "hsac.yml"))
    hp = dataclasses.replace(hp, seed=args.seed, steps=args.steps or hp.steps,
                             features=tuple(args.features or ()) or hp.features)
    path = train_hsac(hp)
    print(f"wrote {path}")
    return 0


def _train_sb3(args: argparse.Namespace) -> int:
    from ltima.training.common.hyperparams import from_zoo, load_hyperparams, split_hyperparams
    from ltima.training.rl.sb3_baselines import SB3Args, train_sb3

    if args.init:
        raise ValueError(f"--init starts only the hybrid PPO (hppo) from a BC checkpoint, not "
                         f"{args.algo}")
    if args.cost_limit is not None:
        raise ValueError(f"--cost-limit (PPO-Lagrangian) is a variant of the hybrid PPO (hppo), "
                         f"not of {args.algo}")
    if args.features:
        raise ValueError(f"--features are extra inputs of bc, dagger and hppo, not of "
                         f"{args.algo} (SB3 reads the observation alone)")
    if args.data:
        raise ValueError(f"--data (demonstrations) is read by bc, dagger and hppo, not by "
                         f"{args.algo}")
    settings = from_zoo(args.algo, load_hyperparams(args.algo, args.env, args.hyperparams),
                        str(args.hyperparams or f"{args.algo}.yml"))
    sb3 = split_hyperparams(SB3Args(algo=args.algo, env=args.env, out=args.out, run=args.run),
                            settings)
    sb3 = dataclasses.replace(sb3, seed=args.seed, steps=args.steps or sb3.steps)
    path = train_sb3(sb3)
    print(f"wrote {path}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    from ltima.training.common.suites import SUITES
    from ltima.training.policies.registry import SPEC_HELP

    p = sub.add_parser("evaluate", help="score policies against the MILP expert on a suite")
    p.add_argument("--policy", action="append",
                   help=f"{SPEC_HELP}; repeat for several (default: goal-seeker, route-follower, every shipped "
                        f"checkpoint, and dagger behind shield: and filter:). The expert and "
                        f"random are always flown: they anchor the score")
    p.add_argument("--suite", choices=SUITES, default="paper")
    p.add_argument("--episodes", type=positive(int, "--episodes"),
                   help="fly only the first N cases of the suite")
    p.add_argument("--workers", type=positive(int, "--workers"), default=1,
                   help="processes (default 1)")
    p.add_argument("--out", default="out/evaluation", help="folder for evaluation.md/.json, figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster ('local' starts one)")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("aggregate", help="fly every run (seed) of every entry over a suite and "
                                          "aggregate over runs and cases (IQM, optimality gap, "
                                          "profiles)")
    p.add_argument("--entries", help="YAML file of entries (docs/evaluation/entries.yml)")
    p.add_argument("--entry", action="append", metavar="NAME=SPEC[,SPEC...]",
                   help="an entry: policy specs or folders of run folders; repeatable")
    p.add_argument("--suite", choices=SUITES, default="heldout")
    p.add_argument("--baseline", help="an entry's name: every other entry's probability of "
                                      "improvement over it")
    p.add_argument("--reps", type=positive(int, "--reps"), default=2000,
                   help="bootstrap resamples (default 2000)")
    p.add_argument("--workers", type=positive(int, "--workers"), default=1)
    p.add_argument("--out", default="out/runs.json", help="the result file (strict JSON)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_aggregate)

    p = sub.add_parser("leaderboard", help="the leaderboard page from a result file of "
                                            "ltima aggregate")
    p.add_argument("--runs", default="docs/evaluation/runs.json")
    p.add_argument("--out", default="docs/leaderboard.md")
    p.add_argument("--check", action="store_true",
                   help="write nothing; fail if --out is not what --runs generates")
    p.set_defaults(func=cmd_leaderboard)

    p = sub.add_parser("demos", help="the MILP expert's demonstrations on training streets")
    p.add_argument("--episodes", type=positive(int, "--episodes"), default=100)
    p.add_argument("--suite", default="train", help="only 'train': training seeds")
    p.add_argument("--first-seed", type=number(int, "--first-seed", 0), default=0,
                   help="first training seed (default 0)")
    p.add_argument("--kind", choices=("street", "hard"), default="street",
                   help="random streets (RandomStreet-v0's generator) or hard streets")
    p.add_argument("--workers", type=positive(int, "--workers"), default=1)
    p.add_argument("--out", default="data/demos", help="dataset folder (resumes if it exists)")
    p.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster ('local' starts one)")
    p.add_argument("--rays", type=positive(int, "--rays"), default=16,
                   help="range readings in the recorded observation (the env's n_rays)")
    p.add_argument("--ray-range", type=positive(float, "--ray-range"), default=60.0, help="their cap [m]")
    p.add_argument("--label-margin", type=number(float, "--label-margin", 0.0, 5.0), default=0.0,
                   help="robust demonstrator: the expert plans with every safety margin widened "
                        "by this [m] (the env still judges the true margin)")
    p.add_argument("--learner", metavar="SPEC",
                   help="fly this policy (a checkpoint or any policy spec, e.g. "
                        "strategy:strategy) and label the states it visits (DAgger's data)")
    p.add_argument("--beta", type=fraction("--beta"), default=1.0,
                   help="with --learner: probability of flying the expert's label at each "
                        "step (default 1: the expert flies)")
    p.add_argument("--strategies", action="store_true",
                   help="record each label's strategy (the canonical key of its solve: what "
                        "ltima train strategy learns from)")
    p.add_argument("--reobserve", metavar="DATASET",
                   help="replay DATASET's episodes into --out with this observation (no solves)")
    p.add_argument("--minari", metavar="DATASET_ID",
                   help="also export the expert episodes as a Minari dataset (e.g. "
                        "ltima/milp-expert-v0; needs the minari extra)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_demos)

    p = sub.add_parser("train", help="train a policy: bc or dagger from the expert, hppo "
                                      "(hybrid-action PPO), hsac (hybrid SAC), ppo or sac "
                                      "(SB3), maskppo "
                                      "(sb3-contrib's MaskablePPO) from reward; strategy (the "
                                      "learned strategy planner) from the expert's strategies")
    p.add_argument("algo", choices=("bc", "dagger", "hppo", "hsac", "ppo", "sac", "maskppo",
                                    "strategy"))
    p.add_argument("--data", action="append", default=None,
                   help="dataset folder(s) of expert demonstrations: bc and dagger train on "
                   "them (default data/demos); hppo's behaviour-cloning term (bc_coef in "
                   "--hyperparams) reads them; strategy trains on those made with ltima demos "
                   "--strategies (default data/strategies)")
    p.add_argument("--out", default="runs", help="parent of the run folder")
    p.add_argument("--run", help="dagger and the RL algorithms: an existing run folder to "
                   "resume")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--epochs", type=positive(int, "--epochs"), default=None,
                   help="bc, dagger (default 60), strategy (default 80): training epochs")
    p.add_argument("--top-k", type=positive(int, "--top-k"), default=8,
                   help="strategy: candidates the planner tries before the MILP decides")
    p.add_argument("--features", action="append", choices=("route", "local"),
                   help="bc, dagger, hppo: extra inputs (repeatable): route = the cost-to-go's "
                   "next waypoints, local = the nearest enlarged obstacles and walls")
    p.add_argument("--hidden", type=positive(int, "--hidden"), nargs="+", metavar="UNITS",
                   help="bc, dagger, strategy: the MLP trunk's layer widths (default 256 256)")
    p.add_argument("--mirror", action="store_true",
                   help="bc, dagger: also train on every row mirrored in y = 0")
    p.add_argument("--maneuver-weight", type=number(float, "--maneuver-weight", 0.0), default=1.0,
                   help="bc, dagger: weight of rows whose label is a maneuver")
    p.add_argument("--learner-weight", type=number(float, "--learner-weight", 0.0), default=1.0,
                   help="dagger: weight of rows from the learner's own states")
    p.add_argument("--rounds", type=positive(int, "--rounds"), default=4, help="dagger rounds")
    p.add_argument("--episodes-per-round", type=positive(int, "--episodes-per-round"),
                   default=120)
    p.add_argument("--beta0", type=fraction("--beta0"), default=0.5,
                   help="dagger: probability of flying the expert's label in round 0")
    p.add_argument("--hard-fraction", type=fraction("--hard-fraction"), default=0.5,
                   help="dagger: fraction of each round's streets that are hard streets")
    p.add_argument("--workers", type=positive(int, "--workers"), default=2)
    p.add_argument("--ray", metavar="ADDRESS", help="label on a Ray cluster ('local' starts one)")
    p.add_argument("--env", default="ltima/RandomStreet-v0", help="RL algorithms: the env id")
    p.add_argument("--steps", type=positive(int, "--steps"),
                   help="RL algorithms: environment steps")
    p.add_argument("--init", metavar="CHECKPOINT",
                   help="hppo: start the actor from this behaviour-cloned checkpoint")
    p.add_argument("--cost-limit", type=number(float, "--cost-limit", 0.0), metavar="D",
                   help="hppo: PPO-Lagrangian, at most D episodic cost (steps entering a "
                        "safety margin) on average")
    p.add_argument("--hyperparams", metavar="YAML",
                   help="RL algorithms: settings per env id (default "
                        "the shipped ltima/training/hyperparams/ALGO.yml)")
    p.set_defaults(func=cmd_train)
