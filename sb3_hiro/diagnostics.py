"""
Diagnostics of a HIRO model that the learning curves alone do not show.

:func:`low_level_probe` measures the low level on its own, apart from the goals its high level
happens to propose: from states visited under random actions it is given an x, y subgoal in
``±fraction`` of the goal half-range (every other goal dim asks to keep the state as it is) and acts
deterministically for c steps, the goal carried by the goal transition h (eq. (1)). The distance
left over the distance asked for is 1 where it did not get closer and 0 where it reached the subgoal.
The high level's subgoals move with its own training, so the low level's distance to *them*
(``rollout/subgoal_final_distance``) can stay flat while the low level learns; the probe's goals do
not move; :func:`subgoal_distance_by_dims` splits the distance to its own subgoals by groups of goal
dims. :func:`point_steering_controller` is the reference the Point tasks' probe is read against:
a hand-written low level that steers straight at its goal. :func:`clone_low_level` fits the low
level's actor network to such a controller by regression: the probe of the clone tells what the
network can represent, apart from how TD3 learns it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, NamedTuple

import gymnasium as gym
import numpy as np

if TYPE_CHECKING:
    from sb3_hiro.hiro import HIRO


#: a low level: raw ``[state, goal]`` rows and ``deterministic`` to actions scaled to [-1, 1] (``HIRO.low_level_actions``)
LowLevel = Callable[[np.ndarray, bool], np.ndarray]


@contextmanager
def low_level_replaced(model: HIRO, low_level: LowLevel | None) -> Iterator[None]:
    """Within the block, ``model``'s hierarchy acts with ``low_level`` in place of its own (``None``: its own)."""
    if low_level is None:
        yield
        return
    model.low_level_actions = low_level  # type: ignore[method-assign]
    try:
        yield
    finally:
        del model.low_level_actions  # the instance attribute: the method again


def low_level_probe(
    model: HIRO,
    env_id: str,
    trials: int = 50,
    fraction: float = 0.2,
    seed: int = 0,
    low_level: LowLevel | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> np.ndarray:
    """
    How far the low level gets towards fixed x, y subgoals in c steps.

    Deterministic for a given model and ``seed``; it steps its own env and leaves the model's
    training state (buffers, random generators, schedules) alone.

    :param model: a HIRO model with raw goals (``goal_representation="raw"``) whose first two goal
        dims are x, y (a Box or a goal-conditioned Dict observation, e.g. ``achieved_goal`` first)
    :param env_id: the Gymnasium ID of its task
    :param trials: number of subgoals asked for
    :param fraction: the subgoals' x, y offsets are uniform in ``±fraction`` of the goal half-range
    :param seed: seeds the env, its random actions and the subgoals
    :param low_level: a low level to probe in place of the model's own (e.g. :func:`point_steering_controller`)
    :param env_kwargs: the env's keyword arguments (``gym.make``'s)
    :return: x, y distance left after c steps / x, y distance asked for, one value per trial
    """
    if model.representation is not None:
        raise ValueError(
            f"low_level_probe needs raw goals with x, y as their first two dims, got "
            f"goal_representation={model.goal_representation!r}: the learned phi has no x, y to aim at"
        )
    if trials < 1:
        raise ValueError(f"trials must be a positive integer, got {trials!r}")
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must be in (0, 1] (a share of the goal half-range), got {fraction!r}")
    half_range = model.resolved_goal_half_range
    if len(half_range) < 2:
        raise ValueError(
            f"low_level_probe needs x, y as the first two goal dims; this model's goals have {len(half_range)} dim"
        )
    act = model.low_level_actions if low_level is None else low_level
    env = gym.make(env_id, **(env_kwargs or {}))
    env.action_space.seed(seed)
    rng = np.random.default_rng(seed)
    ratios = np.empty(trials)
    for trial in range(trials):
        obs, _ = env.reset(seed=seed + trial)
        for _ in range(rng.integers(0, 50)):
            obs, *_ = env.step(env.action_space.sample())
        offset = np.zeros_like(half_range)
        offset[:2] = rng.uniform(-fraction, fraction, 2) * half_range[:2]
        subgoal = model.low_input.goal_dims(model.flat_observations(obs))[0] + offset  # absolute goal: s_t + g_t
        for _ in range(model.c):
            flat = model.flat_observations(obs)
            goal = (subgoal - model.low_input.goal_dims(flat)[0])[None]  # h: g_{t+1} = s_t + g_t - s_{t+1}
            scaled = act(model.low_input(flat, goal.astype(np.float32)), True)
            obs, _, terminated, truncated, _ = env.step(model.policy.unscale_action(scaled)[0])
            if terminated or truncated:
                break
        left = subgoal[:2] - model.low_input.goal_dims(model.flat_observations(obs))[0, :2]
        ratios[trial] = np.linalg.norm(left) / max(float(np.linalg.norm(offset[:2])), 1e-8)
    env.close()
    return ratios


def point_steering_controller(model: HIRO) -> Callable[[np.ndarray, bool], np.ndarray]:
    """
    A hand-written low level for the Point agent, in place of ``model.low_level_actions``: turn
    towards the goal (or away from it and reverse, whichever needs less turning), and drive at the
    speed that reaches it, slowed by the heading error left after this step's turn.

    It reads the yaw and the goal from the low level's input rows, so it runs through the same code
    path as the learned low level; its probe tells what is reachable in c steps of the agent's bounded
    speed and turn.

    :param model: a HIRO model on a Point task (x, y goals; the agent's qpos x, y, yaw first)
    :return: a function ``(low_obs, deterministic) -> actions scaled to [-1, 1]``, like ``model.low_level_actions``
    """
    from sb3_hiro_envs.agents import PointAgent

    matches = np.flatnonzero(model.low_input.state_indices == 2)
    point_like = model.action_space.shape == (2,) and tuple(model.low_input.goal_indices) == (0, 1) and len(matches) == 1
    if model.representation is not None or not point_like:
        raise ValueError("point_steering_controller needs a Point task with raw x, y goals and the yaw at obs[2]")
    yaw_index = int(matches[0])
    half = (model.action_space.high - model.action_space.low) / 2  # speed 1, turn 0.25
    max_step = PointAgent.SPEED_SCALE  # the distance of one step at full speed

    def wrap(angle: np.ndarray) -> np.ndarray:
        return (angle + np.pi) % (2 * np.pi) - np.pi

    def actions(low_obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        yaw, dx, dy = low_obs[:, yaw_index], low_obs[:, -2], low_obs[:, -1]
        angle = wrap(np.arctan2(dy, dx) - yaw)
        reverse = np.abs(angle) > np.pi / 2  # reversing needs less turning
        angle = np.where(reverse, wrap(angle + np.pi), angle)
        turn = np.clip(angle, -half[1], half[1])
        speed = np.minimum(1.0, np.hypot(dx, dy) / max_step) * np.maximum(0.0, np.cos(angle - turn))
        speed = np.where(reverse, -speed, speed)
        return (np.stack([speed, turn], axis=-1) / half).astype(np.float32)

    return actions


def clone_low_level(
    model: HIRO,
    controller: Callable[[np.ndarray, bool], np.ndarray],
    env_id: str,
    steps: int = 5000,
    samples: int = 20_000,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    seed: int = 0,
) -> list[float]:
    """
    Fit the low level's actor to a controller by behaviour cloning (mean squared error on the actions).

    The inputs are low-level input rows of states visited under random actions (the env's own
    episodes) with goals drawn as in the low level's pre-training, ``N(0, (0.5 * half_range)^2)``
    per goal dim. The actor is trained in place, and its target copied from it; the critics are left
    alone. With ``controller=point_steering_controller(model)`` the probe of the clone is what the
    network can represent of steering.

    :param model: a HIRO model with raw goals
    :param controller: ``(low_obs, deterministic) -> actions scaled to [-1, 1]``, as ``point_steering_controller`` returns
    :param env_id: the Gymnasium ID of its task
    :param steps: Adam steps
    :param samples: number of (state, goal) rows
    :param batch_size: rows per step
    :param learning_rate: Adam's learning rate
    :param seed: seeds the env, its random actions, the goals and the batches
    :return: the loss of every 100th step
    """
    import torch as th

    from sb3_hiro.arguments import check_positive

    if model.representation is not None:
        raise ValueError(f"clone_low_level needs raw goals, got goal_representation={model.goal_representation!r}")
    for name, value in (("steps", steps), ("samples", samples), ("batch_size", batch_size)):
        check_positive(name, value, integer=True)
    check_positive("learning_rate", learning_rate)
    env = gym.make(env_id)
    env.action_space.seed(seed)
    rng = np.random.default_rng(seed)
    states = []
    obs, _ = env.reset(seed=seed)
    for _ in range(samples):
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        states.append(obs.astype(np.float32))
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()
    half_range = model.resolved_goal_half_range
    goals = rng.normal(0.0, 0.5, (samples, len(half_range))) * half_range
    rows = model.low_input(np.stack(states), goals.astype(np.float32))
    inputs = th.as_tensor(rows, device=model.device)
    targets = th.as_tensor(controller(rows, True), device=model.device)
    actor = model.policy.actor
    optimizer = th.optim.Adam(actor.parameters(), lr=learning_rate)
    generator = th.Generator().manual_seed(seed)
    losses = []
    model.policy.set_training_mode(True)
    for step in range(steps):
        batch = th.randint(0, samples, (batch_size,), generator=generator).to(model.device)
        loss = th.nn.functional.mse_loss(actor(inputs[batch]), targets[batch])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if step % 100 == 0:
            losses.append(float(loss.detach()))
    model.policy.set_training_mode(False)
    model.policy.actor_target.load_state_dict(actor.state_dict())
    return losses


#: the groups of the Ant's 15 goal dims (``goal_space="full"``: qpos[:15])
ANT_GOAL_GROUPS: dict[str, tuple[int, ...]] = {
    "x, y": (0, 1),
    "z": (2,),
    "orientation": (3, 4, 5, 6),
    "joints": tuple(range(7, 15)),
}


def subgoal_distance_by_dims(
    model: HIRO,
    env_id: str,
    groups: dict[str, tuple[int, ...]] | None = None,
    episodes: int = 3,
    deterministic: bool = True,
    seed: int = 0,
    low_level: LowLevel | None = None,
) -> dict[str, tuple[float, float]]:
    """
    The low level's distance to its own subgoals at the end of each window, per group of goal dims.

    Runs the whole hierarchy on evaluation episodes (``evaluate=True``), as ``predict`` does, and
    at every new goal compares the subgoal of the window that just ended with the state it reached:
    per group, the mean distance left at the windows' ends over the mean distance at their starts (1:
    no closer; ``rollout/subgoal_distance_ratio`` measures the same over all goal dims together, as
    the mean of each window's ratio).
    Where one group dominates the distance (x, y on the Ant), the others show what the low level
    reaches of the rest of its goal.

    :param model: a HIRO model with raw goals
    :param env_id: the Gymnasium ID of its task
    :param groups: names and indices into the goal dims; None: all goal dims as one group
    :param episodes: number of episodes
    :param deterministic: both levels without exploration noise (False: with the training noise)
    :param seed: seeds the episodes
    :param low_level: a low level to act with in place of the model's own (e.g. :func:`point_steering_controller`)
    :return: per group, ``(distance left / distance at the start, mean distance at the start)``
    """
    if model.representation is not None:
        raise ValueError(f"subgoal_distance_by_dims needs raw goals, got goal_representation={model.goal_representation!r}")
    if episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    goal_dim = len(model.resolved_goal_half_range)
    groups = {"all": tuple(range(goal_dim))} if groups is None else groups
    for name, indices in groups.items():
        if len(indices) == 0 or not all(0 <= int(i) < goal_dim for i in indices):
            raise ValueError(f"groups[{name!r}] must be indices into the {goal_dim} goal dims, got {indices!r}")
    starts: dict[str, list[float]] = {name: [] for name in groups}
    ends: dict[str, list[float]] = {name: [] for name in groups}
    with low_level_replaced(model, low_level):
        env = gym.make(env_id, evaluate=True)
        for episode in range(episodes):
            obs, _ = env.reset(seed=seed + episode)
            state, start, done, window = None, True, False, None
            while not done:
                action, state = model.predict(obs, state=state, episode_start=np.array([start]), deterministic=deterministic)
                subgoals, steps = state
                if steps[0] == 1:  # a new goal: the previous window ended at this obs
                    reached = model.low_input.goal_dims(obs.astype(np.float32))
                    if window is not None:
                        subgoal, start_state = window
                        for name, indices in groups.items():
                            index = list(indices)
                            starts[name].append(float(np.linalg.norm((subgoal - start_state)[index])))
                            ends[name].append(float(np.linalg.norm((subgoal - reached)[index])))
                    window = (subgoals[0].copy(), reached)
                obs, _, terminated, truncated, _ = env.step(action)
                start, done = False, terminated or truncated
        env.close()
    return {
        name: (float(np.mean(ends[name]) / max(np.mean(starts[name]), 1e-8)), float(np.mean(starts[name]))) for name in groups
    }


def high_level_goal_saturation(
    model: HIRO,
    env_id: str,
    episodes: int = 2,
    threshold: float = 0.9,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
) -> float:
    """
    How often the high level asks for goals at the edge of the goal range.

    The high level's actor ends in a tanh scaled to the goal range; where it sits at the edge, the
    high level picks among the corners of the range (a direction, not a place) and its gradient
    through the tanh is nearly 0. Runs deterministic evaluation episodes (the evaluation protocol's
    env, on its target) and looks at the goal proposed at each of the high level's decisions, as
    ``predict``'s state gives it.

    :param model: a HIRO model
    :param env_id: the Gymnasium ID of its task
    :param episodes: number of evaluation episodes
    :param threshold: a goal dim counts as at the edge where ``|g| > threshold * half_range``
    :param seed: seeds the episodes
    :param env_kwargs: the env's keyword arguments (``gym.make``'s)
    :return: the share of goal dims at the edge, over all decisions of all episodes
    """
    if episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    _check_threshold(threshold)
    goals = [w.goal for episode in range(episodes) for w in evaluation_windows(model, env_id, seed + episode, env_kwargs)]
    return _edge_share(model, np.stack(goals), threshold)


def _check_threshold(threshold: float) -> None:
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"threshold must be in (0, 1) (a share of the goal half-range), got {threshold!r}")


def _edge_share(model: HIRO, goals: np.ndarray, threshold: float) -> float:
    """The share of the dims of ``goals`` (goal units, shape (n, goal_dim)) beyond ``threshold`` of the half-range."""
    return float(np.mean(np.abs(goals) > threshold * model.resolved_goal_half_range))


class Window(NamedTuple):
    """One of the high level's decisions in an evaluation episode, and how the low level followed it."""

    #: the raw flat observation s_t where the window starts
    state: np.ndarray
    #: the goal g_t proposed there (goal units: a change of the goal dims)
    goal: np.ndarray
    #: the x, y distance to the subgoal s_t + g_t left at the window's end, over the one asked for (g_t's x, y)
    distance_ratio: float


def evaluation_windows(model: HIRO, env_id: str, seed: int = 0, env_kwargs: dict[str, Any] | None = None) -> list[Window]:
    """
    The high level's decisions in one deterministic evaluation episode (the evaluation protocol's env,
    on its target), read from ``predict``'s state: each window's start state, goal and distance ratio.

    :param model: a HIRO model
    :param env_id: the Gymnasium ID of its task
    :param seed: seeds the episode
    :param env_kwargs: the env's keyword arguments (``gym.make``'s)
    :return: the episode's windows, in order
    """
    from sb3_hiro.evaluation import make_env

    env = make_env(env_id, evaluation=True, env_kwargs=env_kwargs)
    obs, _ = env.reset(seed=seed)
    windows: list[Window] = []
    state, start, done = None, True, False
    opened: tuple[np.ndarray, np.ndarray] | None = None
    while not done:
        flat = model.flat_observations(obs)
        action, state = model.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
        subgoals, steps = state
        if steps[0] == 1:  # a goal was set at this step: g = subgoal position - s_t on the goal dims
            opened = (flat[0], subgoals[0] - model.low_input.goal_dims(flat)[0])
        obs, _, terminated, truncated, _ = env.step(action)
        start, done = False, bool(terminated or truncated)
        if opened is not None and (steps[0] == model.c or done):
            left = (subgoals[0] - model.low_input.goal_dims(model.flat_observations(obs))[0])[:2]
            ratio = float(np.linalg.norm(left) / max(float(np.linalg.norm(opened[1][:2])), 1e-8))
            windows.append(Window(opened[0], opened[1], ratio))
            opened = None
    env.close()
    return windows


#: the compass directions of :func:`high_level_snapshot`'s probe goals, in degrees (0: +x, 90: +y)
PROBE_DIRECTIONS = (0, 45, 90, 135, 180, 225, 270, 315)


def _high_q(model: HIRO, obs: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """min(Q1, Q2) of the high level's critic for raw flat observations and goals in goal units."""
    import torch as th

    with th.no_grad():
        obs_t = model.high_level_input(obs)
        goals_t = th.as_tensor((goals / model.resolved_goal_half_range).astype(np.float32), device=model.device)
        q = th.cat(model.high_policy.critic(obs_t, goals_t), dim=1).min(dim=1).values
    return q.cpu().numpy()


def high_level_snapshot(
    model: HIRO, env_id: str, seed: int = 0, env_kwargs: dict[str, Any] | None = None, threshold: float = 0.9
) -> dict[str, float]:
    """
    What the high level proposes from the evaluation start state, what it thinks of it, and how the
    low level follows, in one deterministic evaluation episode (the evaluation protocol's env, on its target).

    From the start state ``s_0``: the first goal's x, y (``goal0_x``, ``goal0_y``), its value
    ``min(Q1, Q2)(s_0, g_0)`` (``q_goal0``), and the value of probe goals at the full x, y half-range
    in each of :data:`PROBE_DIRECTIONS` (``q_dir<deg>``, other goal dims 0), with the best of them
    (``best_probe_dir``), its margin over the proposal (``q_best_probe_minus_goal0``) and how far apart
    the critic holds the directions (``q_dir_spread``: their values' range over their mean size; near
    0, the critic barely tells one direction from another). Over the episode's windows: the mean
    value of the proposed goals (``q_mean``), the share of their dims at the edge of the goal range
    (``edge_share``, as :func:`high_level_goal_saturation`), and the low level's x, y distance to its
    subgoal at each window's end over its distance at the start (``low_ratio_mean``;
    ``low_ratio_first`` for the first window).

    :param model: a HIRO model with raw goals whose first two dims are x, y
    :param env_id: its task
    :param seed: seeds the episode
    :param env_kwargs: the env's keyword arguments (``gym.make``'s)
    :param threshold: a goal dim counts as at the edge where ``|g| > threshold * half_range``
    :return: the numbers above
    """
    goal_dim = len(model.resolved_goal_half_range)
    if model.goal_representation != "raw" or goal_dim < 2:
        raise ValueError(
            f"high_level_snapshot needs raw goals with x, y as their first two dims, got "
            f"goal_representation={model.goal_representation!r} with {goal_dim} goal dims"
        )
    _check_threshold(threshold)
    windows = evaluation_windows(model, env_id, seed, env_kwargs)
    states = np.stack([w.state for w in windows])
    goals = np.stack([w.goal for w in windows])
    row: dict[str, float] = {"goal0_x": float(goals[0, 0]), "goal0_y": float(goals[0, 1])}
    row["q_goal0"] = float(_high_q(model, states[:1], goals[:1])[0])
    probes = np.zeros((len(PROBE_DIRECTIONS), goal_dim), dtype=np.float32)
    angles = np.deg2rad(np.asarray(PROBE_DIRECTIONS, dtype=np.float64))
    # the direction at the full half-range: a corner of the x, y box for the diagonals
    unit = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    unit /= np.abs(unit).max(axis=-1, keepdims=True)
    probes[:, :2] = unit * model.resolved_goal_half_range[:2]
    q_probes = _high_q(model, np.repeat(states[:1], len(probes), axis=0), probes)
    for direction, q in zip(PROBE_DIRECTIONS, q_probes, strict=True):
        row[f"q_dir{direction}"] = float(q)
    row["best_probe_dir"] = float(PROBE_DIRECTIONS[int(np.argmax(q_probes))])
    row["q_best_probe_minus_goal0"] = float(q_probes.max() - row["q_goal0"])
    row["q_dir_spread"] = float((q_probes.max() - q_probes.min()) / max(float(np.abs(q_probes).mean()), 1e-8))
    row["q_mean"] = float(_high_q(model, states, goals).mean())
    row["edge_share"] = _edge_share(model, goals, threshold)
    row["low_ratio_first"] = windows[0].distance_ratio
    row["low_ratio_mean"] = float(np.mean([w.distance_ratio for w in windows]))
    return row


def correction_snapshot(
    model: HIRO, n_windows: int = 1000, region: tuple[float, float, float, float] | None = None
) -> dict[str, float]:
    """
    How the off-policy correction relabels the high level's most recent windows now.

    Runs the model's correction (:meth:`HierarchicalReplayBuffer.relabel`, with the current low-level
    actor) on the ``n_windows`` windows stored last, and reports the share that keep their original
    goal (``original_goal_rate``), that take the achieved change ``s_{t+c} - s_t``
    (``achieved_change_rate``), the mean distance between the stored and the chosen goal
    (``mean_shift``) and the mean score of eq. (5) of the original goal and of the chosen one
    (``score_original``, ``score_chosen``: 0 where the low level's actor reproduces the stored
    actions). With ``region`` (x_min, x_max, y_min, y_max), the same numbers for the windows that
    start inside it (``region_*``, and their count ``region_windows``), e.g. the windows on the way
    round a maze's wall.

    :param model: a HIRO model with the sampling correction
    :param n_windows: how many of the latest windows
    :param region: an x, y box of window starts to report apart (None: none)
    :return: the numbers above (NaN where no window is there)
    """
    import torch as th

    from sb3_hiro.correction import candidate_log_probs, correction_candidates

    buffer = model.high_replay_buffer
    size = buffer.size()
    if size == 0:
        raise ValueError("correction_snapshot: the high-level replay buffer is empty")
    count = min(n_windows, size)
    latest = (buffer.pos - 1 - np.arange(count)) % (buffer.buffer_size if buffer.full else max(buffer.pos, 1))
    windows = buffer.windows_at(latest, model.get_vec_normalize_env())
    half_range = th.as_tensor(model.resolved_goal_half_range, device=model.device)
    achieved = windows.final_goal_dims - windows.state_goal_dims[:, 0]
    with th.no_grad():
        candidates = correction_candidates(
            windows.goals, achieved, half_range, model.n_correction_samples, model.correction_std_scale
        )
        scores = candidate_log_probs(
            model.policy.actor,
            windows.low_states,
            windows.state_goal_dims,
            windows.window_actions,
            windows.window_lengths,
            candidates,
        )
    best = scores.argmax(dim=0)
    chosen = candidates[best, th.arange(count)]
    starts = buffer.observations[latest, 0][:, list(model.low_input.goal_indices[:2])]

    def summary(mask: np.ndarray, prefix: str = "") -> dict[str, float]:
        if not mask.any():
            return {f"{prefix}{key}": float("nan") for key in ("original_goal_rate", "achieved_change_rate", "mean_shift")} | {
                f"{prefix}score_original": float("nan"),
                f"{prefix}score_chosen": float("nan"),
            }
        m = th.as_tensor(mask, device=best.device)
        return {
            f"{prefix}original_goal_rate": float((best[m] == 0).float().mean()),
            f"{prefix}achieved_change_rate": float((best[m] == 1).float().mean()),
            f"{prefix}mean_shift": float((chosen[m] - windows.goals[m]).norm(dim=-1).mean()),
            f"{prefix}score_original": float(scores[0, m].mean()),
            f"{prefix}score_chosen": float(scores.max(dim=0).values[m].mean()),
        }

    row = summary(np.ones(count, dtype=bool))
    if region is not None:
        x_min, x_max, y_min, y_max = region
        inside = (starts[:, 0] >= x_min) & (starts[:, 0] <= x_max) & (starts[:, 1] >= y_min) & (starts[:, 1] <= y_max)
        row |= summary(inside, "region_") | {"region_windows": float(inside.sum())}
    return row
