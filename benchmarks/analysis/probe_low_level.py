"""
How well a HIRO low level reaches the goals it is given: a probe of trained against untrained.

From states visited under random actions, the low level alone gets a goal that asks for an x, y
move (uniform in ``±--fraction`` of the goal half-range, every other goal dim 0: keep the rest of
the state) and acts deterministically for c steps, the goal carried by h. The probe reports the
x, y distance left as a share of the distance asked for (1: it did not get closer; 0: it reached
the subgoal), for the saved model and for a freshly initialised one of the same settings. It also
prints how often the trained high level asks for goals at the edge of the goal range
(:func:`sb3_hiro.diagnostics.high_level_goal_saturation`). On the
Point tasks ``--steer`` adds a hand-written low level that steers straight at its goal
(:func:`sb3_hiro.diagnostics.point_steering_controller`): what is reachable in c steps, and
``--clone N`` a fresh low level of the same networks fitted to that controller in N steps of
behaviour cloning (:func:`sb3_hiro.diagnostics.clone_low_level`): what the networks can represent.
``--by-dims`` adds the low level's distance to its own subgoals, per group of goal dims, over
deterministic evaluation episodes of the whole hierarchy (:func:`sb3_hiro.diagnostics.subgoal_distance_by_dims`;
the Ant's 15 goal dims in x, y / z / orientation / joints).

Usage::

    python benchmarks/analysis/probe_low_level.py --model results/antmaze/models/hiro_seed0.zip --env AntMaze-v0
    python benchmarks/analysis/probe_low_level.py --model results/pointmaze/models/hiro_seed0.zip --env PointMaze-v0 \
        --fraction 0.4 --steer --clone 6000
    python benchmarks/analysis/probe_low_level.py --env AntMaze-v0 --goal-space xy --fraction 0.05   # untrained only
    python benchmarks/analysis/probe_low_level.py --model results/antmaze/models/hiro_seed0.zip --env AntMaze-v0 --by-dims
"""

from __future__ import annotations

import argparse

import numpy as np

import sb3_hiro  # noqa: F401  (registers the envs)
from sb3_hiro import HIRO
from sb3_hiro.cli import check_env_id, check_model_file, check_positive
from sb3_hiro.diagnostics import (
    ANT_GOAL_GROUPS,
    clone_low_level,
    high_level_goal_saturation,
    low_level_probe,
    point_steering_controller,
    subgoal_distance_by_dims,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", help="a saved HIRO model; without it, only the untrained references are probed")
    parser.add_argument("--goal-space", help="without --model: the goal preset of the untrained models (default: the env's)")
    parser.add_argument("--env", default="AntMaze-v0")
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--fraction", type=float, default=0.2, help="x, y goals in ±fraction of the goal half-range")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steer", action="store_true", help="also probe a hand-written Point low level (Point tasks only)")
    parser.add_argument(
        "--clone",
        type=int,
        default=0,
        metavar="STEPS",
        help="also probe a fresh low level behaviour-cloned from the steering controller in STEPS steps (Point tasks only)",
    )
    parser.add_argument(
        "--by-dims",
        action="store_true",
        help="also the distance to its own subgoals per group of goal dims, over 3 evaluation episodes",
    )
    args = parser.parse_args()
    check_model_file(parser, "--model", args.model)
    check_env_id(parser, "--env", args.env)
    check_positive(parser, trials=args.trials, fraction=args.fraction)
    if args.clone < 0:
        parser.error(f"--clone must be 0 (none) or a positive number of steps, got {args.clone}")
    if args.model is not None and args.goal_space is not None:
        parser.error("--goal-space is for the untrained models without --model; a saved model has its own")

    trained = None
    kwargs = {"goal_space": args.goal_space}
    if args.model is not None:
        trained = HIRO.load(args.model, custom_objects={"buffer_size": 1, "high_buffer_size": 1})
        # the same goals (dims and range) as the trained model, so that all of them are asked the same x, y moves
        keys = ("goal_spec", "goal_space", "goal_half_range", "c", "policy_kwargs", "high_policy_kwargs")
        kwargs = {key: getattr(trained, key, None) for key in keys}  # models saved before goal_half_range lack it
    untrained = HIRO("MlpPolicy", args.env, buffer_size=1, high_buffer_size=1, seed=args.seed, **kwargs)
    models = [("untrained", untrained, None)] + ([("trained", trained, None)] if trained is not None else [])
    if args.steer:
        steered = HIRO("MlpPolicy", args.env, buffer_size=1, high_buffer_size=1, seed=args.seed, **kwargs)
        try:
            models.append(("steering", steered, point_steering_controller(steered)))
        except ValueError as error:
            parser.error(f"--steer: {error}")
    if args.clone:
        cloned = HIRO("MlpPolicy", args.env, buffer_size=1, high_buffer_size=1, seed=args.seed, **kwargs)
        try:
            controller = point_steering_controller(cloned)
        except ValueError as error:
            parser.error(f"--clone: {error}")
        losses = clone_low_level(cloned, controller, args.env, steps=args.clone, seed=args.seed)
        print(f"cloned    low level: behaviour-cloning loss {losses[0]:.3f} -> {losses[-1]:.3f} in {args.clone} steps")
        models.append(("cloned", cloned, None))
    half_range = untrained.resolved_goal_half_range
    assert all(np.array_equal(model.resolved_goal_half_range, half_range) for _, model, _ in models)
    for name, model, low_level in models:
        ratios = low_level_probe(model, args.env, args.trials, args.fraction, args.seed, low_level=low_level)
        print(
            f"{name:9s} low level: x, y distance left after c={model.c} steps / distance asked for: "
            f"mean {ratios.mean():.2f} ± {ratios.std() / np.sqrt(len(ratios)):.2f} (median {np.median(ratios):.2f}, "
            f"{args.trials} trials)"
        )
    if args.by_dims:
        groups = ANT_GOAL_GROUPS if tuple(untrained.low_input.goal_indices) == tuple(range(15)) else None
        for name, model, low_level in models:
            by_dims = subgoal_distance_by_dims(model, args.env, groups, seed=args.seed, low_level=low_level)
            print(
                f"{name:9s} distance to its own subgoals left at a window's end / at its start: "
                + ", ".join(f"{group} {ratio:.3f} (start {start:.2f})" for group, (ratio, start) in by_dims.items())
            )
    if trained is not None:
        edge = high_level_goal_saturation(trained, args.env, seed=args.seed)
        print(f"trained   high level: share of goal dims at the edge of the range (|g| > 0.9 half-range): {edge:.2f}")


if __name__ == "__main__":
    main()
