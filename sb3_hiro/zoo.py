"""
rl-zoo3 integration: ``--algo hiro`` through ``python -m sb3_hiro.train``, ``sb3_hiro.enjoy`` and
``sb3_hiro.record_video``.

rl-zoo3's own scripts (``python -m rl_zoo3.train``, ...) check ``--algo`` against their built-in
table while parsing their flags, before any plugin could be imported, so they refuse ``--algo
hiro``. The entry points here are rl-zoo3's scripts with HIRO added to that table first (the
pattern of rl-zoo3's own ``train_sbx.py``), and take every rl-zoo3 flag. In a checkout of
rl-baselines3-zoo, a script of two lines, ``from sb3_hiro.train import main`` and ``main()``,
gives ``--algo hiro`` there too.

rl-zoo3 2.9 has no plugin hook, so :func:`register` adds HIRO to its tables
(``rl_zoo3.utils.ALGOS``, ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` and
``HYPERPARAMS_CONVERTER``) and :class:`HIROExperimentManager` adds, on top of rl-zoo3's
``ExperimentManager``, what its defaults cannot express:

- the packaged ``hyperparams/hiro.yml`` when ``-conf`` is not given (``--algo hiro``);
- the paper's evaluation protocol: the eval env of a task that takes ``evaluate`` gets
  ``evaluate=True`` (its evaluation target) unless ``--eval-env-kwargs`` is given;
- an embedded Optuna storage (an SQLite file in the log folder) and a study name per env,
  so that several ``--optimize`` workers share one study by default.

The entry points :mod:`sb3_hiro.train`, :mod:`sb3_hiro.enjoy` and :mod:`sb3_hiro.record_video`
call :func:`register` and then hand over to rl-zoo3; all flags are rl-zoo3's own. The evaluation
also logs the any-step success and the final distance (:class:`HIROEvalCallback`).
"""

from __future__ import annotations

import functools
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import optuna
import rl_zoo3.hyperparams_opt
import rl_zoo3.utils
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_hiro.defaults import ALGO, DEFAULT_HYPERPARAMS, accepts_evaluate
from sb3_hiro.goals import GoalSpec
from sb3_hiro.hiro import HIRO

#: goal presets searched by the Optuna sampler
GOAL_SPACES = ("xy", "full")


# ---------------------------------------------------------------------- Optuna
def noise_units(env: VecEnv | gym.Env) -> dict[str, list[float]]:
    """
    Half-ranges that give HIRO's absolute exploration noise its scale, read from an env.

    :param env: an env (vectorized or not) of the task
    :return: ``{"action": low-level action half-range, "goal_<preset>": goal half-range of each preset}``
    """
    if isinstance(env, VecEnv):
        action_space, spec = env.action_space, env.get_attr("hiro_goal_spec", indices=[0])[0]
        observation_space = env.observation_space
    else:
        action_space, spec, observation_space = env.action_space, env.get_wrapper_attr("hiro_goal_spec"), env.observation_space
    assert isinstance(action_space, gym.spaces.Box) and isinstance(observation_space, gym.spaces.Box)
    units = {"action": ((action_space.high - action_space.low) / 2).astype(float).tolist()}
    for preset in dict(spec).get("presets", {}):
        goal_spec = GoalSpec.from_dict(spec, preset=preset).resolve(observation_space)
        units[f"goal_{preset}"] = goal_spec.half_range.astype(float).tolist()
    return units


def convert_hiro_params(sampled_params: dict[str, Any], units: dict[str, list[float]] | None = None) -> dict[str, Any]:
    """
    Turn the parameters of a HIRO trial into HIRO's keyword arguments.

    The noises are sampled as fractions of each level's half-range (``exploration_noise_frac``:
    of the env's action, ``high_exploration_noise_frac``: of the goal), as HIRO's own noise is
    absolute; ``units`` (see :func:`noise_units`) turns them into per-dim absolute stds.

    :param sampled_params: the trial's parameters
    :param units: half-ranges of the task (``None``: 1, the fractions are then taken as absolute)
    :return: keyword arguments of :class:`sb3_hiro.HIRO`
    """
    hyperparams = dict(sampled_params)
    units = units or {}
    low_frac = hyperparams.pop("exploration_noise_frac", None)
    high_frac = hyperparams.pop("high_exploration_noise_frac", None)
    if low_frac is not None:
        hyperparams["exploration_noise"] = (low_frac * np.asarray(units.get("action", 1.0))).tolist()
    if high_frac is not None:
        goal_units = units.get(f"goal_{hyperparams.get('goal_space')}", 1.0)
        hyperparams["high_exploration_noise"] = (high_frac * np.asarray(goal_units)).tolist()
    return hyperparams


def sample_hiro_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Optuna sampler of HIRO's hyperparameters (rl-zoo3's sampler signature).

    Searches the goal period c, the critic and actor learning rates (both levels), the batch size,
    tau, both levels' exploration noise (as fractions of their half-ranges, see
    :func:`convert_hiro_params`), the high level's reward scale and the goal space.
    The task's half-ranges are read from the trial's user attributes ``units`` (set by
    :class:`HIROExperimentManager`).

    :param trial: the Optuna trial
    :param n_actions: unused (rl-zoo3's signature)
    :param n_envs: unused (rl-zoo3's signature)
    :param additional_args: unused (rl-zoo3's signature)
    :return: keyword arguments of :class:`sb3_hiro.HIRO`
    """
    units = trial.user_attrs.get("units")
    goal_space = trial.suggest_categorical("goal_space", list(GOAL_SPACES))
    if units is not None and f"goal_{goal_space}" not in units:
        raise optuna.TrialPruned(f"this env offers no goal_space={goal_space!r}")
    params = {
        "c": trial.suggest_categorical("c", [5, 10, 15, 20]),
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "actor_learning_rate": trial.suggest_float("actor_learning_rate", 1e-5, 1e-3, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [64, 100, 128, 256]),
        "tau": trial.suggest_categorical("tau", [0.001, 0.005, 0.01, 0.02]),
        "exploration_noise_frac": trial.suggest_float("exploration_noise_frac", 0.01, 0.5, log=True),
        "high_exploration_noise_frac": trial.suggest_float("high_exploration_noise_frac", 0.01, 0.5, log=True),
        "reward_scale": trial.suggest_float("reward_scale", 0.01, 1.0, log=True),
        "goal_space": goal_space,
    }
    return convert_hiro_params(params, units)


# ---------------------------------------------------------------------- rl-zoo3's experiment manager
def default_storage(log_folder: str) -> str:
    """The embedded Optuna storage: an SQLite file in the log folder (30 s lock timeout, for several workers)."""
    path = Path(log_folder, ALGO, "optuna.db").absolute()
    path.parent.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{path}?timeout=30"


def prepare_study(storage: str, study_name: str | None) -> None:
    """
    Create the tables and the study of an SQLite storage once, under a file lock, so that several
    workers starting together do not race to create them (another database: done by whoever comes first).

    :param storage: an SQLAlchemy URL
    :param study_name: the study (None: nothing to create)
    """
    if not storage.startswith("sqlite:///") or study_name is None:
        return
    lock_path = storage.removeprefix("sqlite:///").split("?")[0] + ".lock"
    with open(lock_path, "w") as lock:
        try:
            import fcntl

            fcntl.flock(lock, fcntl.LOCK_EX)
        except ImportError:  # not POSIX: no lock
            pass
        optuna.create_study(storage=storage, study_name=study_name, direction="maximize", load_if_exists=True)


class HIROEvalCallback(EvalCallback):
    """
    SB3's ``EvalCallback`` that also logs, per evaluation, the any-step success
    (``eval/any_step_success_rate``: ``is_success`` at some step of the episode, what HRAC and HIGL
    report; laxer than the paper's final-step ``eval/success_rate``) and the final distance to the
    target (``eval/final_distance``, from the env's ``info["distance"]``, where it has one).
    """

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self._reached: dict[int, bool] = {}
            self._any_step_successes: list[float] = []
            self._final_distances: list[float] = []
        return super()._on_step()

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        info, env_index = locals_["info"], int(locals_.get("i", 0))
        if not hasattr(self, "_reached"):
            self._reached, self._any_step_successes, self._final_distances = {}, [], []
        self._reached[env_index] = self._reached.get(env_index, False) or bool(info.get("is_success", False))
        if locals_["done"]:
            if "is_success" in info:
                self._any_step_successes.append(float(self._reached[env_index]))
                self.logger.record("eval/any_step_success_rate", float(np.mean(self._any_step_successes)))
            if "distance" in info:
                self._final_distances.append(float(info["distance"]))
                self.logger.record("eval/final_distance", float(np.mean(self._final_distances)))
            self._reached[env_index] = False


class HIROExperimentManager(ExperimentManager):
    """
    rl-zoo3's ``ExperimentManager`` with HIRO's defaults (see the module docstring).

    Takes the same arguments; with ``--algo hiro``, ``config=None`` means the packaged
    ``hyperparams/hiro.yml``, ``storage=None`` the embedded SQLite file and ``study_name=None``
    ``hiro_<env>``.
    """

    def __init__(self, *args: Any, config: str | None = None, **kwargs: Any) -> None:
        super().__init__(*args, config=config, **kwargs)
        self._evaluate_kwarg = accepts_evaluate(self.env_name.gym_id)
        self._noise_units: dict[str, list[float]] | None = None
        if self.algo != ALGO:
            return
        if config is None:
            self.config = str(DEFAULT_HYPERPARAMS)
        if self.optimize_hyperparameters or self.trial_id is not None:
            if self.storage is None:
                self.storage = default_storage(self.log_folder)
            if self.study_name is None:
                self.study_name = f"{ALGO}_{self.env_name.gym_id}"

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> tuple[dict[str, Any], Any, Any, Any]:
        result = super()._preprocess_hyperparams(hyperparams)  # sets env_kwargs from the config, if any
        # the paper's protocol: evaluate on the task's evaluation target, unless told otherwise
        if self._eval_env_kwargs_args is None and self._evaluate_kwarg:
            self.eval_env_kwargs = {**self.env_kwargs, "evaluate": True}
        return result

    def _preprocess_action_noise(
        self, hyperparams: dict[str, Any], saved_hyperparams: dict[str, Any], env: VecEnv
    ) -> dict[str, Any]:
        if self.algo == ALGO and env.has_attr("hiro_goal_spec"):
            self._noise_units = noise_units(env)
        return super()._preprocess_action_noise(hyperparams, saved_hyperparams, env)

    def objective(self, trial: optuna.Trial) -> float:
        if self.algo == ALGO and self._noise_units is not None:
            trial.set_user_attr("units", self._noise_units)
        return super().objective(trial)

    def create_callbacks(self) -> None:
        super().create_callbacks()
        for callback in self.callbacks:
            if type(callback) is EvalCallback:  # rl-zoo3's evaluation: with the any-step success and final distance
                callback.__class__ = HIROEvalCallback

    def hyperparameters_optimization(self) -> None:
        if self.storage is not None:
            prepare_study(self.storage, self.study_name)
        super().hyperparameters_optimization()

    def load_trial(self, storage: str, study_name: str, trial_id: int | None = None, convert: bool = True) -> dict[str, Any]:
        params = super().load_trial(storage, study_name, trial_id, convert=convert and self.algo != ALGO)
        if self.algo != ALGO or not convert:
            return params
        env = gym.make(self.env_name.gym_id, **self.env_kwargs)
        try:
            return convert_hiro_params(params, noise_units(env))
        finally:
            env.close()


# ---------------------------------------------------------------------- enjoy and record_video
def show_subgoals(env: VecEnv | None, subgoals: np.ndarray) -> None:
    """
    Draw each env's current subgoal (absolute x, y: the first two goal dims) with its ``set_subgoal``.

    A no-op for envs without ``set_subgoal``.

    :param env: the vectorized env (or None)
    :param subgoals: absolute subgoal positions, shape (n_envs, goal_dim)
    """
    if env is None or not env.has_attr("set_subgoal"):
        return
    for i in range(env.num_envs):
        env.env_method("set_subgoal", np.asarray(subgoals[i, :2], dtype=np.float64), indices=[i])


class HIROPlayer(HIRO):
    """
    HIRO as enjoy and record_video load it: no replay buffers (``buffer_size=1`` and
    ``high_buffer_size=1``), a clear error for a file that is not a HIRO model, and ``predict``
    sends the current subgoal to the env's subgoal marker (:func:`show_subgoals`).

    The env is the model's (record_video loads with it) or else :attr:`display_env`.
    """

    #: the env to draw subgoals in when the model was loaded without one (enjoy)
    display_env: ClassVar[VecEnv | None] = None

    @classmethod
    def load(cls, path: Any, env: Any = None, **kwargs: Any) -> HIROPlayer:  # type: ignore[override]
        kwargs.setdefault("buffer_size", 1)
        kwargs.setdefault("high_buffer_size", 1)
        try:
            return super().load(path, env=env, **kwargs)  # type: ignore[return-value]
        except (ValueError, KeyError, EOFError, RuntimeError, zipfile.BadZipFile) as error:
            raise ValueError(f"Cannot load a HIRO model from {path}: {error}") from error

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        action, state = super().predict(observation, state, episode_start, deterministic)
        assert state is not None
        show_subgoals(self.env if self.env is not None else HIROPlayer.display_env, state[0])
        return action, state


def playback_env_factory(create_test_env: Callable[..., VecEnv]) -> Callable[..., VecEnv]:
    """
    Wrap rl-zoo3's ``create_test_env`` for enjoy and record_video: a task that takes ``evaluate``
    gets ``evaluate=True`` (the paper's evaluation target) unless ``--env-kwargs`` sets it, and the
    env is remembered as :attr:`HIROPlayer.display_env` for the subgoal marker.

    :param create_test_env: rl-zoo3's function
    :return: the wrapped function
    """

    @functools.wraps(create_test_env)
    def create(env_id: str, *args: Any, env_kwargs: dict[str, Any] | None = None, **kwargs: Any) -> VecEnv:
        env_kwargs = dict(env_kwargs or {})
        if accepts_evaluate(env_id):
            env_kwargs.setdefault("evaluate", True)
        env = create_test_env(env_id, *args, env_kwargs=env_kwargs, **kwargs)
        HIROPlayer.display_env = env
        return env

    return create


# ---------------------------------------------------------------------- registration
def register(player: bool = False) -> None:
    """
    Add HIRO to rl-zoo3's tables (idempotent).

    :param player: register :class:`HIROPlayer` (enjoy, record_video) instead of :class:`sb3_hiro.HIRO` (train)
    """
    rl_zoo3.utils.ALGOS[ALGO] = HIROPlayer if player else HIRO
    rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER[ALGO] = sample_hiro_params
    rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER[ALGO] = convert_hiro_params


__all__ = [
    "ALGO",
    "DEFAULT_HYPERPARAMS",
    "HIROExperimentManager",
    "HIROPlayer",
    "convert_hiro_params",
    "noise_units",
    "playback_env_factory",
    "register",
    "sample_hiro_params",
    "show_subgoals",
]
