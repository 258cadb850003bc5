"""
How well a HIRO low level reaches the goals it is given: a probe of trained against untrained.

From states visited under random actions, the low level alone gets a goal that asks for an x, y
move (uniform in ``±--fraction`` of the goal half-range, every other goal dim 0: keep the rest of
the state) and acts deterministically for c steps, the goal carried by h. The probe reports the
x, y distance left as a share of the distance asked for (1: it did not get closer; 0: it reached
the subgoal), for the saved model and for a freshly initialised one of the same settings.

Usage::

    python benchmarks/probe_low_level.py --model results/antmaze/models/hiro_seed0.zip --env AntMaze-v0
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import sb3_hiro  # noqa: F401  (registers the envs)
from sb3_hiro import HIRO


def probe(model: HIRO, env_id: str, trials: int, fraction: float, seed: int) -> np.ndarray:
    """x, y distance left after c steps / x, y distance asked for, one value per trial."""
    env = gym.make(env_id)
    rng = np.random.default_rng(seed)
    half_range = model._goal_half_range
    ratios = []
    for trial in range(trials):
        obs, _ = env.reset(seed=seed + trial)
        for _ in range(rng.integers(0, 50)):
            obs, *_ = env.step(env.action_space.sample())
        goal = np.zeros_like(half_range)
        goal[:2] = rng.uniform(-fraction, fraction, 2) * half_range[:2]
        obs32 = obs.astype(np.float32)[None]
        subgoal = model.low_input.goal_dims(obs32)[0] + goal
        for _ in range(model.c):
            obs32 = obs.astype(np.float32)[None]
            low_obs = model.low_input(obs32, (subgoal - model.low_input.goal_dims(obs32)[0])[None].astype(np.float32))
            action = model.policy.unscale_action(model._low_level_actions(low_obs, explore=False))[0]
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        left = subgoal[:2] - model.low_input.goal_dims(obs.astype(np.float32)[None])[0, :2]
        ratios.append(np.linalg.norm(left) / max(np.linalg.norm(goal[:2]), 1e-8))
    return np.array(ratios)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", required=True)
    parser.add_argument("--env", default="AntMaze-v0")
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--fraction", type=float, default=0.2, help="x, y goals in ±fraction of the goal half-range")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    trained = HIRO.load(args.model, custom_objects={"buffer_size": 1, "high_buffer_size": 1})
    kwargs = {key: getattr(trained, key) for key in ("goal_space", "c", "policy_kwargs", "high_policy_kwargs")}
    untrained = HIRO("MlpPolicy", args.env, buffer_size=1, high_buffer_size=1, seed=args.seed, **kwargs)
    for name, model in (("untrained", untrained), ("trained", trained)):
        ratios = probe(model, args.env, args.trials, args.fraction, args.seed)
        print(
            f"{name:9s} low level: x, y distance left after c={model.c} steps / distance asked for: "
            f"mean {ratios.mean():.2f} ± {ratios.std() / np.sqrt(len(ratios)):.2f} (median {np.median(ratios):.2f}, "
            f"{args.trials} trials)"
        )


if __name__ == "__main__":
    main()
