"""
Training throughput of HIRO against SB3's TD3, side by side in one run.

Both algorithms learn on the same env with the same [300, 300] networks and batch size 100,
alternating (TD3, HIRO, TD3, HIRO, ...) so that both see the same machine load. The speed is env
steps per second inside ``learn``, after the warm-up. The script also prints where HIRO's time
goes (env stepping, low-level update, high-level update, correction, the rest of collection) and
the speed of the batched correction against a loop over candidates.

Usage::

    python benchmarks/speed/throughput.py --env AntMaze-v0 --steps 3000 --repeats 3 --out results/throughput

It writes ``throughput.csv`` (one row per repeat and algorithm) and ``breakdown.csv`` there, and prints
the low-level TD3 update's FLOPs and rate against this core's fp32 matmul rate. ``--one-core`` pins
the process to one core with one torch thread (several seeds sharing a machine)::

    python benchmarks/speed/throughput.py --env AntMaze-v0 --steps 3000 --repeats 3 --one-core \\
        --out results/throughput_one_core

``--sequential-too`` also times HIRO on the release's sequential schedule (``overlap_high_level=False``) in
each repeat: on one core the background thread has no core of its own. Each HIRO timing also gives
the mean time of a low-level update on the main thread (``hiro_low_update_ms``), which the
background high-level job slows where it runs beside it. ``--micro-repeats`` sizes the
micro-benchmarks after the runs (its default, 5, gave the documented numbers). The bfloat16
correction against the float32 one: ``benchmarks/speed/correction_dtype.py``.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import functools
import os
import platform
import resource
import subprocess
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise

import sb3_hiro  # noqa: F401  (registers the envs)
from sb3_hiro import HIRO, candidate_log_probs, correction_candidates, td3_kernels
from sb3_hiro.cli import check_env_id, check_positive
from sb3_hiro.td3_learner import critic_weights_frozen

#: the release's ant goal spec, for Gymnasium's Ant-v5 with x, y kept in the observation
ANT_V5_SPEC = {
    "goal_indices": tuple(range(15)),
    "goal_half_range": (10, 10, 0.5, 1, 1, 1, 1, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3),
    "zeroed_indices": (0, 1),
}


def make_env(env_id: str) -> gym.Env:
    if env_id == "Ant-v5":
        return gym.make("Ant-v5", exclude_current_positions_from_observation=False)
    return gym.make(env_id)


class Timers:
    """Accumulates wall time of wrapped callables by name."""

    def __init__(self) -> None:
        self.total: dict[str, float] = defaultdict(float)

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(fn)
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.total[name] += time.perf_counter() - start

        return timed


def steps_per_second(model: TD3 | HIRO, warmup: int, steps: int) -> float:
    model.learn(warmup)
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def hiro_steps_per_second(model: HIRO, warmup: int, steps: int) -> tuple[float, float]:
    """
    HIRO's env steps/s as :func:`steps_per_second`, and the milliseconds of each low-level update
    during the timed steps (on the main thread, beside the background high-level job where it overlaps).
    """
    model.learn(warmup)
    update, times = model.low_learner.update, []

    def timed(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return update(*args, **kwargs)
        finally:
            times.append(time.perf_counter() - start)

    model.low_learner.update = timed  # type: ignore[method-assign]
    start = time.perf_counter()
    try:
        model.learn(steps, reset_num_timesteps=False)
    finally:
        del model.low_learner.update  # the instance attribute: the method again
    return steps / (time.perf_counter() - start), 1000 * float(np.mean(times)) if times else float("nan")


def make_td3(env_id: str, warmup: int, seed: int) -> TD3:
    env = make_env(env_id)
    n_actions = env.action_space.shape[0]
    return TD3(
        "MlpPolicy",
        env,
        batch_size=100,
        learning_starts=warmup,
        buffer_size=200_000,
        policy_kwargs=dict(net_arch=[300, 300]),
        action_noise=NormalActionNoise(np.zeros(n_actions), 0.1 * np.ones(n_actions)),
        seed=seed,
    )


def make_hiro(env_id: str, warmup: int, seed: int, **kwargs: Any) -> HIRO:
    spec = ANT_V5_SPEC if env_id == "Ant-v5" else None
    return HIRO("MlpPolicy", make_env(env_id), goal_spec=spec, learning_starts=warmup, seed=seed, **kwargs)


def hiro_breakdown(env_id: str, warmup: int, steps: int, seed: int) -> dict[str, float]:
    """Milliseconds per env step in each part of HIRO's training loop, run sequentially to attribute them."""
    model = make_hiro(env_id, warmup, seed, overlap_high_level=False)
    model.learn(warmup)
    timers = Timers()
    env = model.get_env()
    assert env is not None
    env.step = timers.wrap("env step", env.step)  # type: ignore[method-assign]
    model.low_learner.update = timers.wrap("low-level update", model.low_learner.update)  # type: ignore[method-assign]
    model.high_learner.update = timers.wrap(  # type: ignore[method-assign]
        "high-level update (without correction)", model.high_learner.update
    )
    buffer = model.high_replay_buffer
    buffer.sample_windows = timers.wrap("high-level sample", buffer.sample_windows)  # type: ignore[method-assign]
    model.replay_buffer.sample = timers.wrap("low-level sample", model.replay_buffer.sample)  # type: ignore[method-assign]
    buffer.relabel = timers.wrap("correction", buffer.relabel)  # type: ignore[method-assign]
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    total = time.perf_counter() - start
    parts = dict(timers.total)
    parts["collection and other overhead"] = total - sum(parts.values())
    return {name: 1000 * value / steps for name, value in parts.items()} | {"total": 1000 * total / steps}


def correction_loop_ratio(model: HIRO, batch_size: int = 100, repeats: int = 5) -> tuple[float, float]:
    """Seconds per correction of a batch: the batched call, and a loop over the 10 candidates."""
    buffer = model.high_replay_buffer
    inds = np.random.randint(0, buffer.size(), size=batch_size)
    window_obs = buffer.to_torch(buffer.window_observations[inds])
    low_states, goal_dims = buffer.low_input.state(window_obs), buffer.low_input.goal_dims(window_obs)
    actions = buffer.to_torch(buffer.window_actions[inds])
    lengths = buffer.to_torch(buffer.window_lengths[inds])
    final = buffer.low_input.goal_dims(buffer.to_torch(buffer.next_observations[inds, 0]))
    goals = buffer.to_torch(buffer.actions[inds, 0])
    half = buffer.to_torch(buffer.goal_spec.half_range)
    candidates = correction_candidates(goals, final - goal_dims[:, 0], half)
    actor = model.policy.actor

    def batched() -> None:
        with th.no_grad():
            candidate_log_probs(actor, low_states, goal_dims, actions, lengths, candidates)

    def looped() -> None:
        with th.no_grad():
            for k in range(len(candidates)):
                candidate_log_probs(actor, low_states, goal_dims, actions, lengths, candidates[k : k + 1])

    results = []
    for fn in (batched, looped):
        fn()
        start = time.perf_counter()
        for _ in range(repeats):
            fn()
        results.append((time.perf_counter() - start) / repeats)
    return results[0], results[1]


def _full_buffers_rss(env_id: str, warmup: int, queue: Any) -> None:
    """Child process: HIRO with the default buffers, ``warmup`` steps then as many trained, then every buffer page written."""
    model = make_hiro(env_id, warmup, 0)
    model.learn(2 * warmup)
    for buffer in (model.replay_buffer, model.high_replay_buffer):
        for value in vars(buffer).values():
            if isinstance(value, np.ndarray):
                value.fill(1)  # as full as after 2M steps: every page resident
    queue.put(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)


def full_buffers_peak_rss(env_id: str, warmup: int = 500) -> float:
    """Peak RSS (MB) of a HIRO process whose default-size replay buffers are full (trained ``warmup`` steps first)."""
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    process = context.Process(target=_full_buffers_rss, args=(env_id, warmup, queue))
    process.start()
    rss = queue.get()
    process.join()
    return rss


def matmul_peak_gflops(size: int = 1024, repeats: int = 20, rows: int | None = None) -> float:
    """
    This core's fp32 matmul rate (GFLOP/s) at the current torch thread count: the best of ``repeats``
    products of a ``rows x size`` and a ``size x size`` matrix (``rows``: ``size``, a square matmul).
    """
    rows = size if rows is None else rows
    a, b = th.randn(rows, size), th.randn(size, size)
    a @ b
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - start)
    return 2 * rows * size**2 / best / 1e9


def low_update_gflops(model: HIRO, repeats: int = 200) -> tuple[float, float, float]:
    """
    The low-level TD3 update alone on sampled batches: its FLOPs (counted by torch's FlopCounterMode),
    milliseconds per update and GFLOP/s (the mean over ``repeats`` updates, actor included every
    ``policy_delay``).
    """
    from torch.utils.flop_counter import FlopCounterMode

    batches = [model.replay_buffer.sample(model.batch_size) for _ in range(8)]
    counter = FlopCounterMode(display=False)
    with counter:
        model.low_learner.update(batches[0], model.gamma, update_actor=True)
    with FlopCounterMode(display=False) as critic_only:
        model.low_learner.update(batches[1], model.gamma, update_actor=False)
    flops = (counter.get_total_flops() + (model.policy_delay - 1) * critic_only.get_total_flops()) / model.policy_delay
    start = time.perf_counter()
    for i in range(repeats):
        model.low_learner.update(batches[i % len(batches)], model.gamma, update_actor=(i + 1) % model.policy_delay == 0)
    seconds = (time.perf_counter() - start) / repeats
    return flops, 1000 * seconds, flops / seconds / 1e9


def actor_step_comparison(model: HIRO, repeats: int = 5, steps: int = 100) -> dict[str, float]:
    """
    Milliseconds per low-level actor loss and backward pass: as ``td3_update`` does it for SB3's
    default networks (by hand, ``td3_kernels.actor_loss_by_hand``: the gradient goes through the
    critic to the actions only), as its autograd path does it (the critic's weights frozen, so only
    the actions' gradients go through the critic) and as SB3's TD3 does it (the critic's weight
    gradients computed too, then discarded); the best of ``repeats`` interleaved blocks of
    ``steps`` on the same sampled batches.
    """
    policy = model.policy
    batches = [model.replay_buffer.sample(model.batch_size) for _ in range(8)]
    networks = td3_kernels.hand_written_networks(policy)

    def through_autograd(frozen: bool) -> Callable[[th.Tensor], None]:
        def step(obs: th.Tensor) -> None:
            with critic_weights_frozen(policy) if frozen else contextlib.nullcontext():
                loss = -policy.critic.q1_forward(obs, policy.actor(obs)).mean()
                policy.actor.optimizer.zero_grad(set_to_none=True)
                policy.critic.optimizer.zero_grad(set_to_none=True)
                loss.backward()

        return step

    modes: dict[str, Callable[[th.Tensor], Any]] = {}
    if networks is not None:
        modes["by hand (sb3_hiro)"] = lambda obs: td3_kernels.actor_loss_by_hand(policy, networks, obs)
    modes["critic frozen (sb3_hiro's autograd path)"] = through_autograd(frozen=True)
    modes["critic weight gradients too (SB3's TD3)"] = through_autograd(frozen=False)
    best = dict.fromkeys(modes, float("inf"))
    for _ in range(repeats):
        for name, mode in modes.items():
            start = time.perf_counter()
            for i in range(steps):
                mode(batches[i % len(batches)].observations)
            best[name] = min(best[name], 1000 * (time.perf_counter() - start) / steps)
    policy.actor.optimizer.zero_grad(set_to_none=True)
    policy.critic.optimizer.zero_grad(set_to_none=True)
    return best


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="AntMaze-v0", help="env ID (Ant-v5 uses the release's ant goal spec)")
    parser.add_argument("--steps", type=int, default=3000, help="timed env steps per run, after the warm-up")
    parser.add_argument("--warmup", type=int, default=2500, help="warm-up steps (learning_starts) of both algorithms")
    parser.add_argument("--repeats", type=int, default=3, help="alternating runs of each algorithm")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--out", default="results/throughput", help="output folder")
    parser.add_argument(
        "--sequential-too",
        action="store_true",
        help="in each repeat also time HIRO with overlap_high_level=False (the release's sequential schedule)",
    )
    parser.add_argument(
        "--one-core",
        action="store_true",
        help="pin the whole process to one core (as taskset -c 0) with 1 torch thread: several seeds sharing a machine",
    )
    parser.add_argument(
        "--correction-dtype",
        default="float32",
        choices=["float32", "bfloat16"],
        help="HIRO's correction_dtype in the timed runs",
    )
    parser.add_argument(
        "--micro-repeats",
        type=int,
        default=5,
        help="repeats of each micro-benchmark after the runs (the correction batched and looped; "
        "the actor step's blocks); the low-level update alone is timed over 40 times as many updates",
    )
    args = parser.parse_args()
    check_env_id(parser, "--env", args.env)
    check_positive(
        parser,
        steps=args.steps,
        repeats=args.repeats,
        threads=args.threads,
        micro_repeats=args.micro_repeats,
    )
    if args.warmup < 0:
        parser.error(f"--warmup must be 0 or a positive number of steps, got {args.warmup}")
    if args.one_core:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        args.threads = 1
    th.set_num_threads(args.threads)
    os.makedirs(args.out, exist_ok=True)
    machine = platform.processor() or platform.machine()
    print(f"commit {git_commit()}, {machine}, {os.cpu_count()} cores, torch {th.__version__}")
    cores = len(os.sched_getaffinity(0))
    print(
        f"env {args.env}, {args.steps} timed steps after {args.warmup} warm-up steps, {args.threads} torch thread(s), "
        f"{cores} core(s) usable"
    )

    rows = []
    for repeat in range(args.repeats):
        td3 = steps_per_second(make_td3(args.env, args.warmup, repeat), args.warmup, args.steps)
        model = make_hiro(args.env, args.warmup, repeat, correction_dtype=args.correction_dtype)
        hiro, update_ms = hiro_steps_per_second(model, args.warmup, args.steps)
        row = {
            "repeat": repeat,
            "td3_steps_per_s": round(td3, 1),
            "hiro_steps_per_s": round(hiro, 1),
            "hiro_low_update_ms": round(update_ms, 3),
        }
        line = (
            f"repeat {repeat}: TD3 {td3:.1f} steps/s, HIRO {hiro:.1f} steps/s, ratio HIRO/TD3 {hiro / td3:.2f} "
            f"(its low-level update {update_ms:.2f} ms)"
        )
        if args.sequential_too:
            sequential_model = make_hiro(
                args.env, args.warmup, repeat, correction_dtype=args.correction_dtype, overlap_high_level=False
            )
            sequential, sequential_update_ms = hiro_steps_per_second(sequential_model, args.warmup, args.steps)
            row["hiro_sequential_steps_per_s"] = round(sequential, 1)
            row["hiro_sequential_low_update_ms"] = round(sequential_update_ms, 3)
            line += (
                f"; HIRO sequential {sequential:.1f} steps/s, ratio {sequential / td3:.2f} "
                f"(its low-level update {sequential_update_ms:.2f} ms)"
            )
        rows.append(row)
        print(line, flush=True)
    td3s, hiros = np.array([r["td3_steps_per_s"] for r in rows]), np.array([r["hiro_steps_per_s"] for r in rows])
    ratios = hiros / td3s
    print(f"mean: TD3 {td3s.mean():.1f}, HIRO {hiros.mean():.1f}, ratio {ratios.mean():.2f} (min {ratios.min():.2f})")
    if args.sequential_too:
        sequentials = np.array([r["hiro_sequential_steps_per_s"] for r in rows]) / td3s
        print(f"HIRO sequential / TD3: {sequentials.mean():.2f} (min {sequentials.min():.2f})")
    with open(os.path.join(args.out, "throughput.csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)

    breakdown = hiro_breakdown(args.env, args.warmup, args.steps, seed=0)
    total = breakdown.pop("total")
    print(f"HIRO time per env step, sequential schedule (overlap_high_level=False): {total:.2f} ms")
    for name, ms in sorted(breakdown.items(), key=lambda kv: -kv[1]):
        print(f"  {name:42s} {ms:6.2f} ms  {100 * ms / total:5.1f}%")
    with open(os.path.join(args.out, "breakdown.csv"), "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["part", "ms_per_env_step", "share"])
        for name, ms in breakdown.items():
            writer.writerow([name, round(ms, 3), round(ms / total, 3)])

    flops, ms, gflops = low_update_gflops(model, repeats=40 * args.micro_repeats)
    peak = matmul_peak_gflops()
    width = model.policy.actor.mu[2].in_features  # the hidden layers' width
    at_batch = matmul_peak_gflops(width, repeats=200, rows=model.batch_size)
    print(
        f"low-level TD3 update: {flops / 1e6:.0f} MFLOP in {ms:.2f} ms = {gflops:.1f} GFLOP/s, "
        f"{100 * gflops / peak:.0f}% of this core's fp32 matmul rate ({peak:.1f} GFLOP/s, 1024^2 matmul); "
        f"a {model.batch_size} x {width} by {width} x {width} matmul alone, the update's largest, runs at "
        f"{at_batch:.1f} GFLOP/s ({100 * at_batch / peak:.0f}%)"
    )
    actor_ms = actor_step_comparison(model, repeats=args.micro_repeats)
    print("low-level actor loss + backward: " + ", ".join(f"{name} {ms:.2f} ms" for name, ms in actor_ms.items()))
    batched, looped = correction_loop_ratio(model, repeats=args.micro_repeats)
    print(
        f"correction of a batch of 100 windows: batched {1000 * batched:.1f} ms, loop over candidates "
        f"{1000 * looped:.1f} ms (batched is {looped / batched:.1f}x faster)"
    )
    rss = full_buffers_peak_rss(args.env, warmup=min(500, max(args.warmup, 1)))
    print(f"peak RSS of a HIRO process with full default buffers (200k transitions, 200k windows): {rss:.0f} MB")


if __name__ == "__main__":
    main()
