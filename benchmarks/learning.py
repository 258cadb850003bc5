"""
Learning curves of HIRO, HIRO without correction and flat TD3 (SB3), several seeds each.

Every ``--eval-freq`` env steps each run is evaluated with the paper's protocol: deterministic
actions, the task's evaluation target (``evaluate=True``), success = ``is_success`` at the final
step of the episode, averaged over ``--eval-episodes`` episodes (the paper: 50). Runs go in
parallel processes (``--workers``, one per core by default). HIRO's settings are the task's entry
of the packaged ``hyperparams/hiro.yml``; flat TD3 uses the same networks, batch size, critic
learning rate, warm-up and low-level exploration noise. On goal-conditioned Dict envs
(Gymnasium-Robotics'), ``td3_her`` and ``sac_her`` are SB3's TD3 and SAC with ``HerReplayBuffer``
(4 future goals) and the same settings (SAC explores by its own entropy-tuned policy). The entry's
rl-zoo3 ``env_wrapper`` wraps the env of every row, as rl-zoo3 wraps it for training.

Usage::

    python benchmarks/learning.py --env PointMaze-v0 --algos hiro hiro_no_correction td3 \\
        --seeds 0 1 2 --steps 200000 --eval-freq 10000 --eval-episodes 10 --out results/pointmaze

``--set KEY=VALUE ... --tag NAME`` runs HIRO's rows with changed settings, named ``<algo>NAME``::

    python benchmarks/learning.py --algos hiro --set high_actor_learning_rate=1e-4 --tag _hlr1e-4

``--env-kwargs KEY=VALUE ... --tag NAME`` gives the env keyword arguments, for training and evaluation alike
(the evaluation still takes the task's evaluation target), e.g. the release's uniform training targets of Push::

    python benchmarks/learning.py --env PointPush-v0 --algos hiro --env-kwargs multi_target=True --tag _multi

It writes ``runs/<algo>_seed<k>.csv`` (one row per evaluation), ``models/<algo>_seed<k>.zip``,
``curves.csv`` (mean and standard error over seeds), ``curves.png``, ``best/<algo>_seed<k>.csv`` (the model of
the run's best evaluation re-evaluated on ``--best-episodes`` fresh episodes) and ``summary.csv`` (one row per
algorithm: the final evaluation, seeds successful at some evaluation, the best evaluation) in ``--out``.
``--plot-only`` redraws from existing CSVs. A run longer than one sitting can be split:
``--checkpoint`` saves each run's model and replay buffers in ``checkpoints/`` at every evaluation
(and keeps the model of each evaluation, ``<algo>_seed<k>_step<N>.zip``), and the same command
with ``--resume`` goes on from there (the rows after the checkpoint are dropped; the episode
running at the checkpoint is cut short, and loading seeds the random streams again from the run's
seed, so past a resume a run repeats another resume of the same checkpoint, not the run that was
never stopped)::

    python benchmarks/learning.py --env AntMaze-v0 --algos hiro --seeds 0 --steps 1000000 \\
        --eval-freq 50000 --eval-episodes 5 --checkpoint --resume --out results/antmaze

``--best-so-far`` trains nothing: it re-evaluates the best model each run of the command has kept so
far, as the run's end will, into ``best/`` (for a run still in progress; another process may be
training it)::

    python benchmarks/learning.py --env AntMaze-v0 --algos hiro --seeds 0 --best-so-far --out results/antmaze

``--ray [ADDRESS]`` runs each (algo, seed) as a Ray task, on a local Ray cluster or on the one at ADDRESS,
writing to ``--storage`` (a directory all nodes share) and bringing the rows back to ``--out``; a run lost with
its worker or node is retried from its last checkpoint (docs/cluster.md)::

    python benchmarks/learning.py --env AntPush-v0 --algos hiro --seeds 0 1 2 --steps 3000000 --eval-freq 50000 \\
        --checkpoint --resume --ray auto --storage /mnt/shared/antpush --out results/antpush

Besides the evaluation, each row of a HIRO run holds the
low level's distance to its own subgoals over the training windows since the last evaluation, and
the low level probed alone on fixed x, y subgoals (``low_level_probe``: ``--probe-trials`` moves in
``±--probe-fraction`` of the goal half-range, see :func:`sb3_hiro.diagnostics.low_level_probe`).
"""

from __future__ import annotations

import argparse
import csv
import inspect
import json
import os
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from sb3_hiro.cli import parse_key_values
from sb3_hiro.evaluation import evaluate, make_env

#: the variants this benchmark knows, and how each differs from the task's HIRO entry
ALGOS: dict[str, dict[str, Any]] = {
    "hiro": {},
    "hiro_no_correction": {"correction": None},
    # the paper's variants and ablations (Table 1, "Ablative Analysis", appendix)
    "hiro_fun_correction": {"correction": "fun"},
    "hiro_importance_correction": {"correction": "importance"},
    "hiro_low_relabel": {"low_relabel_fraction": 0.5},
    "hiro_pretrained_frozen_low": {"low_pretrain_steps": 50_000, "freeze_low_level": True, "correction": None},
    "hiro_cosine_reward": {"intrinsic_reward": "cosine"},
    "hiro_sparse_reward": {"intrinsic_reward": "sparse", "sparse_reward_radius": 1.0},
    "hiro_learned_representation": {"goal_representation": "learned"},
    "fun_all": {"correction": "fun", "intrinsic_reward": "cosine", "goal_representation": "learned"},
    "hiro_xy": {"goal_space": "xy"},
    "hiro_full": {"goal_space": "full"},
    "hiro_mse": {"critic_loss": "mse"},
    "td3": {},
    # SB3's TD3 and SAC with HerReplayBuffer (4 future goals), for goal-conditioned Dict envs (Gymnasium-Robotics)
    "td3_her": {},
    "sac_her": {},
}
#: the zoo env_wrapper that make_env gives every Dict env itself (use_entry_wrappers applies the others)
SUCCESS_INFO = "sb3_hiro.dict_obs.SuccessInfo"
#: SB3's usual HER settings
HER_KWARGS = {"n_sampled_goal": 4, "goal_selection_strategy": "future"}
#: the rows that are SB3's flat agents (TD3, SAC), not HIRO
FLAT = ("td3", "td3_her", "sac_her")
#: the flat rows that relabel with HER, on goal-conditioned Dict envs only
HER_ROWS = ("td3_her", "sac_her")


def flat_class(algo: str) -> type:
    """SB3's class of a flat row: SAC for ``sac_her``, TD3 for the others."""
    from stable_baselines3 import SAC, TD3

    return SAC if algo == "sac_her" else TD3


def hiro_hyperparams(env_id: str, conf_file: str | Path | None = None) -> dict[str, Any]:
    """
    The env's entry of a hyperparameter file, as HIRO keyword arguments.

    :param env_id: the entry's name
    :param conf_file: a file of hiro.yml's format (rl-zoo3's); ``None``: the packaged hyperparams/hiro.yml
    """
    import yaml

    from sb3_hiro.defaults import DEFAULT_HYPERPARAMS

    with open(DEFAULT_HYPERPARAMS if conf_file is None else conf_file) as f:
        entry = dict(yaml.safe_load(f)[env_id])
    entry.pop("n_timesteps", None)
    entry.pop("policy", None)
    entry.pop("env_wrapper", None)  # the zoo's: use_entry_wrappers applies it
    if isinstance(entry.get("policy_kwargs"), str):
        entry["policy_kwargs"] = eval(entry["policy_kwargs"])  # the zoo's own convention for this field
    if isinstance(entry.get("train_freq"), list):
        entry["train_freq"] = tuple(entry["train_freq"])  # YAML has no tuples; rl-zoo3 converts it the same way
    return entry


def entry_wrappers(env_id: str, conf_file: str | Path | None = None) -> list[tuple[str, dict[str, Any]]]:
    """
    The wrappers of the env's entry (rl-zoo3's ``env_wrapper``: a class path, a ``{path: kwargs}`` mapping, or a
    list of either) as (class path, kwargs) in the order they wrap, without SuccessInfo, which
    :func:`sb3_hiro.evaluation.make_env` gives every Dict env.

    :raises ValueError: for an ``env_wrapper`` of none of those forms
    """
    import yaml

    from sb3_hiro.defaults import DEFAULT_HYPERPARAMS

    with open(DEFAULT_HYPERPARAMS if conf_file is None else conf_file) as f:
        spec = (yaml.safe_load(f)[env_id] or {}).get("env_wrapper")
    items = [] if spec is None else spec if isinstance(spec, list) else [spec]
    wrappers = []
    for item in items:
        if isinstance(item, str):
            wrappers.append((item, {}))
        elif isinstance(item, dict) and len(item) == 1 and isinstance(next(iter(item.values())) or {}, dict):
            ((path, kwargs),) = item.items()
            wrappers.append((path, dict(kwargs or {})))
        else:
            raise ValueError(
                f"the {env_id} entry's env_wrapper {spec!r}: each wrapper must be a class path or a one-key mapping "
                "{class path: keyword arguments}, as rl-zoo3 reads it"
            )
    return [(path, kwargs) for path, kwargs in wrappers if path != SUCCESS_INFO]


#: each env ID's spec as its package registered it, before :func:`use_entry_wrappers` changed it
_REGISTERED: dict[str, Any] = {}


def use_entry_wrappers(env_id: str, conf_file: str | Path | None = None) -> None:
    """
    Register ``env_id`` again in this process with its entry's wrappers (:func:`entry_wrappers`) as the spec's
    ``additional_wrappers``, so that every ``gym.make(env_id)`` of the run (training, evaluations, the probe, the
    best model's re-evaluation) gives the env that rl-zoo3 trains on for that entry, and so do the flat rows.

    :raises ValueError: for a wrapper that cannot be imported
    """
    import dataclasses
    import importlib

    import gymnasium as gym
    from gymnasium.envs.registration import WrapperSpec

    wrappers = entry_wrappers(env_id, conf_file)
    specs = []
    for path, kwargs in wrappers:
        module, _, name = path.rpartition(".")
        try:
            getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError, ValueError) as error:
            raise ValueError(f"the {env_id} entry's env_wrapper {path}: cannot be imported ({error})") from error
        specs.append(WrapperSpec(name=name, entry_point=f"{module}:{name}", kwargs=kwargs))
    registered = _REGISTERED.setdefault(env_id, gym.spec(env_id))  # as its package registered it
    gym.registry[env_id] = dataclasses.replace(registered, additional_wrappers=registered.additional_wrappers + tuple(specs))


def check_env_argument(
    parser: argparse.ArgumentParser, env_id: str, gym_packages: list[str], conf_file: str | None = None
) -> None:
    """Stop with a usage error, before any run starts, if ``env_id`` is not registered (after ``--gym-packages``)
    or has no entry in the hyperparameter file (``--conf-file``; the packaged hyperparams/hiro.yml), which
    every row reads (flat TD3's too)."""
    import yaml

    from sb3_hiro.cli import check_env_id
    from sb3_hiro.defaults import DEFAULT_HYPERPARAMS

    check_env_id(parser, "--env", env_id, gym_packages)
    path = DEFAULT_HYPERPARAMS if conf_file is None else Path(conf_file)
    if not path.is_file():
        parser.error(f"--conf-file {conf_file} is not a file (a hyperparameter file of hiro.yml's format)")
    try:
        with open(path) as f:
            entries = yaml.safe_load(f)
    except yaml.YAMLError as error:
        parser.error(f"--conf-file {conf_file} is not valid YAML: {error}")
    if not isinstance(entries, dict):
        parser.error(f"{path} must map env IDs to their settings (hiro.yml's format), got a {type(entries).__name__}")
    if env_id not in entries:
        parser.error(f"--env {env_id} has no entry in {path}; the entries: {sorted(entries)}")
    try:
        use_entry_wrappers(env_id, conf_file)
    except ValueError as error:
        parser.error(str(error))


def check_env_kwargs_argument(parser: argparse.ArgumentParser, env_id: str, pairs: list[str]) -> None:
    """Stop with a usage error, before any run starts, if the env cannot be made with ``--env-kwargs``
    (an argument it does not take, a value it refuses)."""
    import gymnasium as gym

    env_kwargs = parse_key_values(pairs, flag="--env-kwargs", of="an argument of the env")
    if not env_kwargs:
        return
    try:
        gym.make(env_id, **env_kwargs).close()
    except (ValueError, TypeError, gym.error.Error) as error:
        parser.error(f"--env {env_id} with --env-kwargs {' '.join(pairs)}: {error}")


def check_settings_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, Any]:
    """Check ``--set``, ``--env-kwargs`` and ``--tag`` (a usage error otherwise); return ``--set``'s overrides."""
    try:
        overrides = parse_key_values(args.set)
        env_kwargs = parse_key_values(args.env_kwargs, flag="--env-kwargs", of="an argument of the env")
    except ValueError as error:
        parser.error(str(error))
    if overrides and not args.tag:
        parser.error("--set changes the settings, so give the rows a --tag to tell them apart")
    if env_kwargs and not args.tag:
        parser.error("--env-kwargs changes the env, so give the rows a --tag to tell them apart")
    if "evaluate" in env_kwargs:
        parser.error("--env-kwargs evaluate=...: the protocol sets it (True for evaluation only); leave it out")
    if overrides and set(FLAT) & set(args.algos):
        parser.error("--set applies to HIRO's rows only; run td3 in a command of its own")
    return overrides


def check_env_kwargs(record: Path, env_kwargs: dict[str, Any] | None) -> None:
    """A resumed run's env must be the checkpoint's: ``record`` holds the env kwargs it was trained with
    (a checkpoint written before they were recorded had none)."""
    trained = json.loads(record.read_text()) if record.exists() else {}
    asked = json.loads(json.dumps(env_kwargs or {}, sort_keys=True))  # as the record holds them (tuples as lists)
    if trained != asked:
        raise ValueError(
            f"--resume: the checkpoint beside {record} was trained with --env-kwargs {trained!r}, but this command asks "
            f"for {asked!r}. Give the command the checkpoint's env, or another --out or --tag to start afresh"
        )


def make_model(algo: str, env: Any, params: dict[str, Any], overrides: dict[str, Any] | None, seed: int) -> tuple[Any, tuple]:
    """The row's model on ``env`` and the names of the settings a resume must match."""
    import gymnasium as gym
    from stable_baselines3 import HerReplayBuffer
    from stable_baselines3.common.noise import NormalActionNoise

    from sb3_hiro import HIRO

    goal_conditioned = isinstance(env.observation_space, gym.spaces.Dict)
    policy = "MultiInputPolicy" if goal_conditioned else "MlpPolicy"
    if algo in HER_ROWS and not goal_conditioned:
        raise ValueError(f"{algo} needs a goal-conditioned Dict env (Gymnasium-Robotics'), {env.spec.id} is not one")
    if algo in FLAT:
        noise = np.broadcast_to(np.asarray(params.get("exploration_noise", 1.0), dtype=np.float64), env.action_space.shape)
        half = (env.action_space.high - env.action_space.low) / 2
        her = {"replay_buffer_class": HerReplayBuffer, "replay_buffer_kwargs": HER_KWARGS} if algo in HER_ROWS else {}
        # TD3 explores with Gaussian action noise (SB3 adds it in [-1, 1] units); SAC by its entropy-tuned policy
        exploration = {} if algo == "sac_her" else {"action_noise": NormalActionNoise(np.zeros_like(noise), noise / half)}
        model: Any = flat_class(algo)(
            policy,
            env,
            **her,
            **exploration,
            learning_rate=params.get("learning_rate", 1e-3),
            buffer_size=params.get("buffer_size", 200_000),
            learning_starts=params.get("learning_starts", 2500),
            batch_size=params.get("batch_size", 100),
            tau=params.get("tau", 0.005),
            gamma=params.get("gamma", 0.99),
            policy_kwargs=params.get("policy_kwargs"),
            seed=seed,
        )
        settings = ("learning_rate", "buffer_size", "learning_starts", "batch_size", "tau", "gamma", "policy_kwargs")
    else:
        kwargs = {**params, **ALGOS[algo], **(overrides or {})}
        model = HIRO(policy, env, seed=seed, **kwargs)
        settings = tuple(kwargs)
    return model, settings


def run(
    algo: str,
    env_id: str,
    seed: int,
    steps: int,
    eval_freq: int,
    eval_episodes: int,
    out: str,
    overrides: dict[str, Any] | None = None,
    tag: str = "",
    probe_trials: int = 50,
    probe_fraction: float = 0.2,
    checkpoint: bool = False,
    resume: bool = False,
    best_episodes: int = 50,
    diagnose: bool = False,
    diagnose_region: tuple[float, float, float, float] | None = None,
    gym_packages: tuple[str, ...] = (),
    conf_file: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> str:
    """
    One seed of one algorithm; returns the path of its CSV.

    :param overrides: HIRO keyword arguments applied over the task's entry and the row's own
    :param tag: appended to the algorithm's name in the files and the legend (``<algo><tag>``)
    :param probe_trials: trials of :func:`sb3_hiro.diagnostics.low_level_probe` at each evaluation
        (HIRO with raw goals only; 0: no probe)
    :param probe_fraction: the probe's x, y subgoals, in ``±probe_fraction`` of the goal half-range
    :param checkpoint: at every evaluation, save the model and its replay buffers in ``<out>/checkpoints``
        (``<row>_seed<k>.zip`` and ``<row>_seed<k>_replay_buffer.pkl``, the latest only), and keep a copy of
        the model of every evaluation (``<row>_seed<k>_step<N>.zip``)
    :param resume: continue from the run's checkpoint when there is one (its CSV rows up to the checkpoint
        are kept; the episode running at the checkpoint is cut short and the random streams start again
        from the seed, as after any ``load``: the rows that follow repeat another resume of the same checkpoint,
        not the uninterrupted run's)
    :param best_episodes: the model of the run's best evaluation (highest final-step success, then
        smallest final distance; the earliest of equals) is kept as ``models/<row>_seed<k>_best.zip``
        and re-evaluated at the end on this many fresh episodes, into ``best/<row>_seed<k>.csv``
        (the paper's Table 1 reports the best policy of a run); 0: neither
    :param diagnose: at each evaluation of a HIRO run (raw goals; flat or Dict observations), also write
        the high level's view from the evaluation start and the correction of the latest windows
        (:func:`sb3_hiro.diagnostics.high_level_snapshot`, :func:`~sb3_hiro.diagnostics.correction_snapshot`)
        to ``diagnostics/<row>_seed<k>.csv``, one row per evaluation
    :param diagnose_region: the x, y box (x_min, x_max, y_min, y_max) of window starts that the
        correction's numbers are also given for (``region_*``)
    :param gym_packages: modules to import first, to register their envs (e.g. ``gymnasium_robotics``)
    :param conf_file: the hyperparameter file whose entry for ``env_id`` the rows build on (hiro.yml's
        format; flat TD3 takes its learning rates, buffer, warm-up, batch, tau, discount, exploration
        noise and networks); ``None``: the packaged hyperparams/hiro.yml
    :param env_kwargs: the env's keyword arguments, for training, evaluation and the probe alike (e.g.
        ``{"multi_target": True}``); a resumed run must name the same (they are kept beside its checkpoint)
    """
    from sb3_hiro.cli import import_gym_packages

    import_gym_packages(gym_packages)
    use_entry_wrappers(env_id, conf_file)
    if algo in FLAT and overrides:
        raise ValueError("--set applies to HIRO's rows only; run td3 in a command of its own")
    import torch as th

    th.set_num_threads(1)
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_hiro.diagnostics import low_level_probe

    params = hiro_hyperparams(env_id, conf_file)
    env = make_env(env_id, env_kwargs=env_kwargs)
    model, settings = make_model(algo, env, params, overrides, seed)
    if diagnose and algo not in FLAT and model.representation is not None:
        raise ValueError(
            "--diagnose reads the high level's goals as moves in the env's own coordinates; this row's goals live "
            f"in a learned space (goal_representation={model.goal_representation!r}). Drop --diagnose or use "
            "goal_representation='raw'"
        )
    name = f"{algo}{tag}"

    path = Path(out) / "runs" / f"{name}_seed{seed}.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    saved = Path(out) / "checkpoints" / f"{name}_seed{seed}.zip"
    saved_buffer = saved.with_name(f"{name}_seed{seed}_replay_buffer.pkl")
    resumed_rows: list[dict[str, str]] = []
    resumed = resume and saved.exists() and saved_buffer.exists()
    env_record = saved.with_name(f"{name}_seed{seed}_env_kwargs.json")
    if resumed:
        check_env_kwargs(env_record, env_kwargs)
        loaded = type(model).load(saved, env=env)
        changed = [key for key in settings if not _same_setting(getattr(model, key, None), getattr(loaded, key, None))]
        if changed:
            raise ValueError(
                f"--resume: the checkpoint {saved} was trained with other settings than this command asks for: "
                + "; ".join(f"{key}={getattr(loaded, key, None)!r}, asked {getattr(model, key, None)!r}" for key in changed)
                + ". Give the command the checkpoint's settings, or another --out or --tag to start afresh"
            )
        model = loaded
        model.load_replay_buffer(saved_buffer)
        if path.exists():
            with open(path, newline="") as f:
                resumed_rows = [row for row in csv.DictReader(f) if int(row["step"]) <= model.num_timesteps]
        print(f"{name} seed {seed}: resumed from {saved} at step {model.num_timesteps}", flush=True)
    fields = [
        "algo",
        "seed",
        "step",
        "success_rate",
        "any_step_success_rate",
        "final_distance",
        "episode_return",
        "subgoal_final_distance",
        "subgoal_distance_ratio",
        "low_level_probe",
        "wall_s",
    ]
    # wall time of the run, the stretches before a resume included
    start = time.time() - (float(resumed_rows[-1]["wall_s"]) if resumed_rows else 0.0)
    best_model = Path(out) / "models" / f"{name}_seed{seed}_best.zip"
    diagnostics_path = Path(out) / "diagnostics" / f"{name}_seed{seed}.csv"
    if diagnose and not resumed and diagnostics_path.exists():
        diagnostics_path.unlink()  # a fresh run: fresh rows
    best: dict[str, Any] = {"score": None, "row": None}
    if resumed_rows and best_model.exists():
        for old in resumed_rows:
            score = _score(old)
            if best["score"] is None or score > best["score"]:
                best.update(score=score, row=old)

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % eval_freq == 0:
                self.write(self.num_timesteps)
            # stop at --steps: with train_freq=(n, "episode") learn() would run on to the episode's end
            return self.num_timesteps < steps

        def write(self, step: int) -> None:
            result = evaluate(model, env_id, eval_episodes, seed, env_kwargs=env_kwargs)
            row = {"algo": name, "seed": seed, "step": step, **result}
            # the low level's distance to its subgoal at the windows' ends, averaged since the last evaluation
            for metric in ("subgoal_final_distance", "subgoal_distance_ratio"):
                key = f"rollout/{metric}"
                row[metric] = self.logger.name_to_value.pop(key, float("nan"))
                self.logger.name_to_count.pop(key, None)
            # the low level alone, on fixed x, y subgoals (its own subgoals above move with the high level)
            row["low_level_probe"] = float("nan")
            if algo not in FLAT and probe_trials > 0 and model.representation is None:
                ratios = low_level_probe(model, env_id, probe_trials, probe_fraction, seed, env_kwargs=env_kwargs)
                row["low_level_probe"] = float(np.mean(ratios))
            row["wall_s"] = round(time.time() - start, 1)
            score = _score(row)
            if best_episodes > 0 and (best["score"] is None or score > best["score"]):
                best.update(score=score, row=dict(row))
                best_model.parent.mkdir(parents=True, exist_ok=True)
                model.save(best_model)
            with open(path, "a", newline="") as f:
                csv.DictWriter(f, fieldnames=fields).writerow(row)
            if diagnose and algo not in FLAT and model.representation is None:
                write_diagnostics(model, env_id, row, diagnose_region, diagnostics_path, env_kwargs)
            print(f"{name} seed {seed} step {step}: {row}", flush=True)
            if checkpoint:
                saved.parent.mkdir(parents=True, exist_ok=True)
                # written beside, then renamed: a run stopped while saving keeps its previous checkpoint
                model.save(saved.with_suffix(".tmp.zip"))
                model.save_replay_buffer(saved_buffer.with_suffix(".tmp.pkl"))
                os.replace(saved.with_suffix(".tmp.zip"), saved)
                os.replace(saved_buffer.with_suffix(".tmp.pkl"), saved_buffer)
                env_record.write_text(json.dumps(env_kwargs or {}, sort_keys=True))
                # the model of every evaluation is kept too (not its buffers), for diagnostics after the run
                shutil.copyfile(saved, saved.with_name(f"{name}_seed{seed}_step{step}.zip"))

    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(resumed_rows)
    callback = Evaluate()
    if steps > model.num_timesteps:
        model.learn(steps - model.num_timesteps, callback=callback, log_interval=None, reset_num_timesteps=not resumed)
    model.save(Path(out) / "models" / f"{name}_seed{seed}.zip")  # explicit: a tag such as _gamma0.95 has a dot
    if best_episodes > 0 and best["row"] is not None:
        write_best(
            type(model).load(best_model, env=env),
            env_id,
            best["row"],
            best_episodes,
            seed,
            Path(out) / "best" / f"{name}_seed{seed}.csv",
            env_kwargs,
        )
    return str(path)


def reevaluate_best(
    algo: str,
    env_id: str,
    seed: int,
    out: str,
    tag: str = "",
    best_episodes: int = 50,
    gym_packages: tuple[str, ...] = (),
    env_kwargs: dict[str, Any] | None = None,
    conf_file: str | None = None,
) -> dict[str, Any] | None:
    """
    The model of a run's best evaluation so far (``models/<row>_seed<k>_best.zip``) re-evaluated on
    ``best_episodes`` fresh episodes into ``best/<row>_seed<k>.csv``, as :func:`run` does at a run's
    end: for a run still in progress (its rows so far in ``runs/<row>_seed<k>.csv``). The run's own
    end writes the file again. Returns the row, or None where the run has no rows or no best model.

    :raises ValueError: if the kept best model is not the one of the best evaluation of the rows
    """
    from sb3_hiro.cli import import_gym_packages

    import_gym_packages(gym_packages)
    use_entry_wrappers(env_id, conf_file)
    import torch as th

    from sb3_hiro import HIRO

    th.set_num_threads(1)
    name = f"{algo}{tag}"
    path = Path(out) / "runs" / f"{name}_seed{seed}.csv"
    best_model = Path(out) / "models" / f"{name}_seed{seed}_best.zip"
    rows: list[dict[str, str]] = []
    if path.exists():
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    if not rows or not best_model.exists():
        print(f"{name} seed {seed}: no {'best model' if rows else 'evaluations'} in {out}; nothing to re-evaluate", flush=True)
        return None
    best_row = max(rows, key=_score)  # the first of equals: the earliest, as run() keeps it
    model = (flat_class(algo) if algo in FLAT else HIRO).load(best_model, env=make_env(env_id, env_kwargs=env_kwargs))
    if model.num_timesteps != int(best_row["step"]):
        raise ValueError(
            f"--best-so-far: {best_model} was saved at step {model.num_timesteps}, but the best evaluation of {path} "
            f"is at step {best_row['step']}; the run's rows and its best model disagree (was the run resumed from an "
            "older checkpoint?)"
        )
    best_path = Path(out) / "best" / f"{name}_seed{seed}.csv"
    return write_best(model, env_id, best_row, best_episodes, seed, best_path, env_kwargs)


def write_diagnostics(
    model: Any,
    env_id: str,
    row: dict[str, Any],
    region: tuple[float, float, float, float] | None,
    path: Path,
    env_kwargs: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One row of ``--diagnose``: the high level's view from the evaluation start and the correction now."""
    from sb3_hiro.diagnostics import correction_snapshot, high_level_snapshot
    from sb3_hiro.evaluation import episode_seed

    diagnostics = {key: row[key] for key in ("algo", "seed", "step", "success_rate")}
    diagnostics |= high_level_snapshot(model, env_id, seed=episode_seed(int(row["seed"])), env_kwargs=env_kwargs)
    if model.high_replay_buffer.size() > 0:
        diagnostics |= correction_snapshot(model, 1000, region)
    path.parent.mkdir(parents=True, exist_ok=True)
    new_file = not path.exists()
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(diagnostics))
        if new_file:
            writer.writeheader()
        writer.writerow(diagnostics)
    return diagnostics


def _score(row: dict[str, Any]) -> tuple[float, float]:
    """
    How an evaluation ranks for the run's best: final-step success, then a smaller final distance; on a
    task scored by its reward (no success rate: AntGather), the evaluation episodes' mean reward.
    """
    success = float(row.get("success_rate") or "nan")
    if not np.isfinite(success):
        reward = float(row.get("episode_return") or "nan")
        return (reward if np.isfinite(reward) else -np.inf), 0.0
    distance = float(row.get("final_distance") or "nan")
    return success, -distance if np.isfinite(distance) else -np.inf


#: the columns of ``best/*.csv``
BEST_FIELDS = (
    "algo",
    "seed",
    "best_step",
    "best_success_rate",
    "best_episode_return",
    "reeval_episodes",
    "reeval_success_rate",
    "reeval_any_step_success_rate",
    "reeval_final_distance",
    "reeval_episode_return",
)

#: the first episode index of the best model's re-evaluation: none of the evaluations' episodes
FRESH_EPISODES = 100_000


def write_best(
    model: Any,
    env_id: str,
    row: dict[str, Any],
    n_episodes: int,
    seed: int,
    path: Path,
    env_kwargs: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Re-evaluate the model of the run's best evaluation on ``n_episodes`` fresh episodes; one CSV row."""
    result = evaluate(model, env_id, n_episodes, seed, first_episode=FRESH_EPISODES, env_kwargs=env_kwargs)
    best_row = {
        "algo": row["algo"],
        "seed": row["seed"],
        "best_step": row["step"],
        "best_success_rate": row["success_rate"],
        "best_episode_return": row.get("episode_return", float("nan")),
        "reeval_episodes": n_episodes,
        "reeval_success_rate": result["success_rate"],
        "reeval_any_step_success_rate": result["any_step_success_rate"],
        "reeval_final_distance": result["final_distance"],
        "reeval_episode_return": result["episode_return"],
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=BEST_FIELDS)
        writer.writeheader()
        writer.writerow(best_row)
    print(f"{row['algo']} seed {seed} best (step {row['step']}), re-evaluated: {best_row}", flush=True)
    return best_row


def _same_setting(first: Any, second: Any) -> bool:
    """Whether two values of a model's setting agree (arrays element-wise; values other than plain ones are not compared)."""
    plain = (bool, int, float, str, tuple, list, dict, np.ndarray, np.generic, type(None))
    if not (isinstance(first, plain) and isinstance(second, plain)):
        return True
    if isinstance(first, (np.ndarray, np.generic, list, tuple)) or isinstance(second, (np.ndarray, np.generic, list, tuple)):
        try:
            return bool(np.array_equal(np.asarray(first, dtype=object), np.asarray(second, dtype=object)))
        except ValueError:
            return False
    return bool(first == second)


#: the columns of ``runs/*.csv`` that ``curves.csv`` averages over seeds
METRICS = (
    "success_rate",
    "any_step_success_rate",
    "final_distance",
    "episode_return",
    "subgoal_final_distance",
    "subgoal_distance_ratio",
    "low_level_probe",
)


def standard_error(values: Any) -> float:
    """The standard error of the mean over the finite values: sample standard deviation (``ddof=1``) / sqrt(n);
    NaN for fewer than two values."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    return float(finite.std(ddof=1) / np.sqrt(finite.size)) if finite.size > 1 else float("nan")


def aggregate(out: str) -> list[dict[str, Any]]:
    """Mean and standard error over seeds at each evaluation step, per algorithm."""
    rows: dict[tuple[str, int], list[dict[str, str]]] = {}
    for path in sorted((Path(out) / "runs").glob("*.csv")):
        with open(path) as f:
            for row in csv.DictReader(f):
                rows.setdefault((row["algo"], int(row["step"])), []).append(row)
    curves = []
    for (algo, step), group in sorted(rows.items()):
        entry: dict[str, Any] = {"algo": algo, "step": step, "n_seeds": len(group)}
        for key in METRICS:
            values = np.array([float(r.get(key) or "nan") for r in group])
            entry[f"{key}_mean"] = float(np.nanmean(values)) if np.isfinite(values).any() else float("nan")
            entry[f"{key}_se"] = standard_error(values)
        curves.append(entry)
    if not curves:
        print(f"no evaluation rows in {out}/runs yet: no curves to draw")
        return curves
    with open(Path(out) / "curves.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(curves[0]))
        writer.writeheader()
        writer.writerows(curves)
    return curves


def summarize(out: str) -> list[dict[str, Any]]:
    """
    One row per algorithm over its seeds, into ``summary.csv``: the final evaluation (the headline
    numbers), how many seeds succeeded at any evaluation, and the best evaluation's model
    re-evaluated on fresh episodes (``best/*.csv``; empty where a run has none).
    """
    runs: dict[str, list[list[dict[str, str]]]] = {}
    for path in sorted((Path(out) / "runs").glob("*.csv")):
        with open(path) as f:
            rows = list(csv.DictReader(f))
        if rows:
            runs.setdefault(rows[0]["algo"], []).append(rows)
    bests: dict[str, list[dict[str, str]]] = {}
    for path in sorted((Path(out) / "best").glob("*.csv")):
        with open(path) as f:
            for row in csv.DictReader(f):
                bests.setdefault(row["algo"], []).append(row)

    def mean_se(values: list[float]) -> tuple[float, float]:
        array = np.asarray(values, dtype=float)
        if not np.isfinite(array).any():
            return float("nan"), float("nan")
        return float(np.nanmean(array)), standard_error(array)

    summary = []
    for algo, seeds in runs.items():
        last = [rows[-1] for rows in seeds]
        entry: dict[str, Any] = {
            "algo": algo,
            "n_seeds": len(seeds),
            "final_step": min(int(row["step"]) for row in last),
            "seeds_ever_successful": sum(any(float(r["success_rate"] or "nan") > 0 for r in rows) for rows in seeds),
        }
        for key in ("success_rate", "any_step_success_rate", "final_distance", "episode_return"):
            entry[f"final_{key}_mean"], entry[f"final_{key}_se"] = mean_se([float(row.get(key) or "nan") for row in last])
        best = bests.get(algo, [])
        entry["best_n_seeds"] = len(best)
        entry["best_success_rate_mean"], entry["best_success_rate_se"] = mean_se(
            [float(row["best_success_rate"]) for row in best]
        )
        entry["best_reeval_success_rate_mean"], entry["best_reeval_success_rate_se"] = mean_se(
            [float(row["reeval_success_rate"]) for row in best]
        )
        # best/ files written before the reward column existed lack it
        entry["best_reeval_episode_return_mean"], entry["best_reeval_episode_return_se"] = mean_se(
            [float(row.get("reeval_episode_return") or "nan") for row in best]
        )
        summary.append(entry)
    if summary:
        with open(Path(out) / "summary.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(summary[0]))
            writer.writeheader()
            writer.writerows(summary)
    return summary


def plot(curves: list[dict[str, Any]], out: str, title: str) -> None:
    """Success rate, final distance to the target and the low level's final distance to its subgoals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [
        ("success_rate", "success rate (final step, eval target)"),
        ("episode_return", "evaluation episode reward\n(apples minus bombs)"),
        ("final_distance", "final distance to the eval target"),
        ("subgoal_final_distance", "low level: distance to its subgoal\nat the end of each window (training)"),
        ("subgoal_distance_ratio", "low level: that distance / the distance\nat the window's start (training)"),
        ("low_level_probe", "low level probed on fixed x, y subgoals:\ndistance left / distance asked for"),
    ]
    # runs recorded before a metric existed leave its column empty: draw only panels with data
    panels = [(key, label) for key, label in panels if any(np.isfinite(float(c[f"{key}_mean"])) for c in curves)]
    if panels and panels[0][0] == "success_rate":  # the reward is the measure only where there is no success rate
        panels = [panel for panel in panels if panel[0] != "episode_return"]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.8), squeeze=False)
    axes = axes[0]
    for index, algo in enumerate(dict.fromkeys(c["algo"] for c in curves)):
        colour = f"C{index}"  # the same colour in every panel, also where an algorithm has no line
        rows = [c for c in curves if c["algo"] == algo]
        steps = np.array([r["step"] for r in rows])
        for ax, (key, _) in zip(axes, panels, strict=True):
            mean = np.array([r[f"{key}_mean"] for r in rows], dtype=float)
            if not np.isfinite(mean).any():
                continue  # flat TD3 has no subgoals
            se = np.array([r[f"{key}_se"] for r in rows], dtype=float)
            ax.plot(steps, mean, color=colour, label=f"{algo} ({rows[-1]['n_seeds']} seeds)")
            ax.fill_between(steps, mean - se, mean + se, color=colour, alpha=0.25)
    for ax, (_, label) in zip(axes, panels, strict=True):
        ax.set_xlabel("env steps")
        ax.set_ylabel(label, fontsize=9)
        ax.grid(alpha=0.3)
    if panels[0][0] == "success_rate":
        axes[0].set_ylim(-0.02, 1.02)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(Path(out) / "curves.png", dpi=80)


#: the position of ``resume`` among :func:`run`'s arguments (a retried Ray task sets it)
RUN_RESUME_INDEX = list(inspect.signature(run).parameters).index("resume")


def check_ray_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> str:
    """Stop with a usage error on a bad ``--ray`` / ``--cpus-per-run`` / ``--storage`` / ``--max-retries``; returns the
    directory the runs write to (``--storage``, else ``--out``)."""
    given = [flag for flag, value in (("--storage", args.storage), ("--cpus-per-run", args.cpus_per_run != 1.0)) if value]
    if args.ray is None:
        if given:
            parser.error(f"{given[0]} applies to --ray runs only; add --ray [ADDRESS]")
        return args.out
    try:
        import ray  # noqa: F401
    except ImportError:
        parser.error('--ray needs Ray, which is not installed: pip install -e ".[cluster]" (or pip install "ray>=2.10")')
    if args.plot_only:
        parser.error("--plot-only runs nothing: drop --ray")
    if not args.cpus_per_run > 0:
        parser.error(f"--cpus-per-run must be a positive number of CPUs, got {args.cpus_per_run}")
    if args.max_retries < 0:
        parser.error(f"--max-retries must be 0 or more, got {args.max_retries}")
    storage = args.storage or args.out
    if "://" in storage:
        parser.error(
            f"--storage {storage}: give a directory that every node mounts at the same path (NFS, or a bucket mounted "
            "with s3fs/gcsfuse); the runs resume from the checkpoint files they read there"
        )
    return storage


def ray_run(function: Any, call: tuple, marker: str, token: str, resume_index: int | None) -> Any:
    """
    One Ray task: ``function(*call)``, a :func:`run` or :func:`reevaluate_best`. ``marker`` records the task's
    attempts under the command's ``token``: an attempt after the first (Ray retries a task whose worker or node
    died) resumes the run from its checkpoint, whatever the command's ``--resume`` (``call[resume_index]``; None:
    the call has no such argument).
    """
    import json
    import socket

    path = Path(marker)
    record = json.loads(path.read_text()) if path.exists() else {}
    attempts = record.get("attempts", 0) + 1 if record.get("token") == token else 1
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"token": token, "attempts": attempts, "pid": os.getpid(), "host": socket.gethostname()}))
    if resume_index is not None and attempts > 1:
        call = (*call[:resume_index], True, *call[resume_index + 1 :])
    return function(*call)


def run_on_ray(
    calls: list[tuple[Any, tuple]], address: str, cpus_per_run: float, max_retries: int, storage: str, out: str
) -> list[Any]:
    """
    Each call as one Ray task of ``cpus_per_run`` CPUs, retried up to ``max_retries`` times when its worker or node
    dies (from the run's last checkpoint, see :func:`ray_run`); then the rows, best models and re-evaluations the
    runs wrote in ``storage`` are copied to ``out``, where the curves and the summary are drawn as for a local run.

    Ray tasks rather than Ray Tune trials: a run's checkpoint is the model and replay buffers that ``--resume``
    already reads, which a retried task finds in ``storage``; Tune would copy that buffer into checkpoint folders of
    its own at every evaluation, and its schedulers and search spaces have nothing to do in a fixed table of seeds.

    :param address: a Ray cluster's address (``auto``, ``HEAD_IP:6379``, ``ray://HEAD_IP:10001``); ``""``: a local
        cluster started for the command
    """
    import uuid

    import ray

    if not ray.is_initialized():
        ray.init(address=address or None, log_to_driver=True)
    token = uuid.uuid4().hex
    task = ray.remote(num_cpus=cpus_per_run, max_retries=max_retries)(ray_run)
    refs = []
    for function, call in calls:
        name = f"{call[0]}{call[8] if function is run else call[4]}_seed{call[2]}"
        marker = str(Path(storage) / "ray" / f"{name}.json")
        refs.append(task.remote(function, call, marker, token, RUN_RESUME_INDEX if function is run else None))
    results = ray.get(refs)
    if Path(storage).resolve() != Path(out).resolve():
        for folder in ("runs", "best", "models", "diagnostics"):
            if (Path(storage) / folder).is_dir():
                shutil.copytree(Path(storage) / folder, Path(out) / folder, dirs_exist_ok=True)
    return results


def job_calls(args: argparse.Namespace, overrides: dict[str, Any], storage: str) -> list[tuple[Any, tuple]]:
    """The command's (function, arguments) per (algo, seed): :func:`run`, or :func:`reevaluate_best` for
    ``--best-so-far``, writing to ``storage`` (``--out``, or ``--storage`` for ``--ray``)."""
    env_kwargs = parse_key_values(args.env_kwargs, flag="--env-kwargs", of="an argument of the env") or None
    calls: list[tuple[Any, tuple]] = []
    for algo, seed in [(algo, seed) for seed in args.seeds for algo in args.algos]:
        if args.best_so_far:
            packages = tuple(args.gym_packages)
            call = (algo, args.env, seed, storage, args.tag, args.best_episodes, packages, env_kwargs, args.conf_file)
            calls.append((reevaluate_best, call))
            continue
        call = (
            algo,
            args.env,
            seed,
            args.steps,
            args.eval_freq,
            args.eval_episodes,
            storage,
            overrides,
            args.tag,
            args.probe_trials,
            args.probe_fraction,
            args.checkpoint,
            args.resume,
            args.best_episodes,
            args.diagnose,
            tuple(args.diagnose_region) if args.diagnose_region else None,
            tuple(args.gym_packages),
            args.conf_file,
            env_kwargs,
        )
        calls.append((run, call))
    return calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="PointMaze-v0")
    parser.add_argument("--algos", nargs="+", default=["hiro", "hiro_no_correction", "td3"], choices=sorted(ALGOS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--eval-freq", type=int, default=10_000)
    parser.add_argument("--eval-episodes", type=int, default=10, help="the paper: 50; fewer on a CPU budget")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", default="results/learning")
    parser.add_argument(
        "--set",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="HIRO keyword arguments over the task's entry, e.g. high_actor_learning_rate=1e-4 (needs --tag)",
    )
    parser.add_argument(
        "--env-kwargs",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="the env's keyword arguments, for training and evaluation alike, e.g. multi_target=True (needs --tag)",
    )
    parser.add_argument(
        "--tag", default="", help="suffix of the rows' names when --set or --env-kwargs is given, e.g. _hlr1e-4"
    )
    parser.add_argument(
        "--conf-file",
        help="the hyperparameter file whose entry for --env the rows build on, in hiro.yml's format (rl-zoo3's "
        "-conf); default: the packaged sb3_hiro/hyperparams/hiro.yml. benchmarks/hiro_point_150k.yml holds the "
        "Point tasks' earlier entry",
    )
    parser.add_argument(
        "--probe-trials",
        type=int,
        default=50,
        help="trials of the low-level probe (sb3_hiro.diagnostics.low_level_probe) at each evaluation; 0: none",
    )
    parser.add_argument(
        "--probe-fraction", type=float, default=0.2, help="the probe's x, y subgoals, in ±this share of the goal half-range"
    )
    parser.add_argument(
        "--checkpoint",
        action="store_true",
        help="save each run's model and replay buffers in <out>/checkpoints at every evaluation, and keep the model of "
        "each evaluation there as <row>_seed<k>_step<N>.zip",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue each run from its checkpoint where it has one (the rows after it are dropped; refused if the "
        "checkpoint was trained with other settings)",
    )
    parser.add_argument(
        "--best-episodes",
        type=int,
        default=50,
        help="fresh episodes on which the model of each run's best evaluation is re-evaluated at its end (the paper: "
        "50); 0: no best model",
    )
    parser.add_argument(
        "--diagnose",
        action="store_true",
        help="at each evaluation of a HIRO run, write the high level's view from the evaluation start and the "
        "correction of the latest windows to <out>/diagnostics/<row>_seed<k>.csv",
    )
    parser.add_argument(
        "--diagnose-region",
        nargs=4,
        type=float,
        metavar=("X_MIN", "X_MAX", "Y_MIN", "Y_MAX"),
        help="with --diagnose: the x, y box of window starts the correction is also reported for "
        "(PointMaze's way round the wall: 6 10 2 10)",
    )
    parser.add_argument(
        "--gym-packages",
        nargs="+",
        default=[],
        help="modules that register more envs, imported in every run (e.g. gymnasium_robotics), as rl-zoo3's flag",
    )
    parser.add_argument(
        "--best-so-far",
        action="store_true",
        help="train nothing: re-evaluate the best model kept so far by each run of the command (its rows in "
        "<out>/runs, its model in <out>/models) on --best-episodes fresh episodes, as at a run's end; for runs in progress",
    )
    parser.add_argument("--plot-only", action="store_true")
    parser.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="run each (algo, seed) as a Ray task instead of in the process pool: on a local Ray cluster started for the "
        "command when no address is given, else on the cluster at ADDRESS (e.g. auto, or HEAD_IP:6379 of `ray start "
        "--head`); a run lost with its worker or node is retried, from its last checkpoint with --checkpoint. Needs the "
        "cluster extra",
    )
    parser.add_argument(
        "--cpus-per-run", type=float, default=1.0, help="with --ray: the CPUs Ray reserves for each run (default 1)"
    )
    parser.add_argument(
        "--storage",
        help="with --ray: a directory that every node sees at the same path (a shared file system), where the runs write "
        "their rows, models and checkpoints; the rows, best models and summaries come back to --out. Default: --out",
    )
    parser.add_argument(
        "--max-retries", type=int, default=3, help="with --ray: how often a run lost with its worker or node is started again"
    )
    args = parser.parse_args()
    overrides = check_settings_arguments(parser, args)
    from sb3_hiro.cli import check_positive

    if not (args.plot_only or args.best_so_far):
        check_positive(parser, steps=args.steps, eval_freq=args.eval_freq, eval_episodes=args.eval_episodes)
    if args.workers <= 0:
        parser.error(f"--workers must be a positive number of processes, got {args.workers}")
    if any(seed < 0 for seed in args.seeds):
        parser.error(f"--seeds must be integers >= 0, got {args.seeds}")
    if not args.plot_only:
        check_env_argument(parser, args.env, args.gym_packages, args.conf_file)
        check_env_kwargs_argument(parser, args.env, args.env_kwargs)
    if args.best_episodes < 0:
        parser.error(f"--best-episodes must be 0 (no best model) or a positive number of episodes, got {args.best_episodes}")
    if args.probe_trials < 0:
        parser.error(f"--probe-trials must be 0 (no probe) or a positive number of trials, got {args.probe_trials}")
    if not 0.0 < args.probe_fraction <= 1.0:
        parser.error(f"--probe-fraction must be in (0, 1] (a share of the goal half-range), got {args.probe_fraction}")

    storage = check_ray_arguments(parser, args)
    if args.best_so_far and (args.plot_only or args.best_episodes == 0):
        parser.error("--best-so-far re-evaluates on --best-episodes episodes: give it a positive number, without --plot-only")

    if args.best_so_far or not args.plot_only:
        calls = job_calls(args, overrides, storage)
        if args.ray is None:
            with ProcessPoolExecutor(max_workers=args.workers) as pool:
                results = [future.result() for future in [pool.submit(function, *call) for function, call in calls]]
        else:
            results = run_on_ray(calls, args.ray, args.cpus_per_run, args.max_retries, storage, args.out)
        if not args.best_so_far:
            for result in results:
                print("done:", result, flush=True)
    curves = aggregate(args.out)
    if curves:
        plot(curves, args.out, f"{args.env}: mean ± standard error over seeds")
    for entry in summarize(args.out):
        if not np.isfinite(entry["final_success_rate_mean"]):  # a task scored by its reward (AntGather)
            print(
                f"{entry['algo']}: step {entry['final_step']}, final evaluation reward "
                f"{entry['final_episode_return_mean']:.2f} ± {entry['final_episode_return_se']:.2f}, best evaluation "
                f"re-evaluated: {entry['best_reeval_episode_return_mean']:.2f} ± {entry['best_reeval_episode_return_se']:.2f} "
                f"({entry['best_n_seeds']} seeds)"
            )
            continue
        print(
            f"{entry['algo']}: step {entry['final_step']}, final success {entry['final_success_rate_mean']:.2f} "
            f"± {entry['final_success_rate_se']:.2f} (any step {entry['final_any_step_success_rate_mean']:.2f}), "
            f"final distance {entry['final_final_distance_mean']:.2f}, successful at some evaluation: "
            f"{entry['seeds_ever_successful']} of {entry['n_seeds']} seeds, best evaluation re-evaluated: "
            f"{entry['best_reeval_success_rate_mean']:.2f} ± {entry['best_reeval_success_rate_se']:.2f} "
            f"({entry['best_n_seeds']} seeds)"
        )


if __name__ == "__main__":
    main()
