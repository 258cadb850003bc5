"""
The bfloat16 correction against the float32 one on the windows of a saved model's high-level buffer.

Prints, over ``--windows`` sampled windows, how often each of two bfloat16 choices picks float32's
candidate: plain bfloat16 (the argmax of scores computed under autocast) and
``correction_dtype="bfloat16"`` (ranked in bfloat16, close calls decided in float32), and the
milliseconds per correction of a batch of ``--batch-size`` windows.

Usage::

    python benchmarks/speed/correction_dtype.py --model results/pointmaze_1m/checkpoints/hiro_seed0.zip \\
        --buffer results/pointmaze_1m/checkpoints/hiro_seed0_replay_buffer.pkl
"""

from __future__ import annotations

import argparse
import time

import torch as th

from sb3_hiro import HIRO
from sb3_hiro.correction import candidate_log_probs, correction_candidates, off_policy_correction


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", required=True, help="a saved HIRO model (.zip)")
    parser.add_argument("--buffer", required=True, help="its replay buffers (HIRO.save_replay_buffer)")
    parser.add_argument("--windows", type=int, default=5000)
    parser.add_argument("--batch-size", type=int, default=100)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    model = HIRO.load(args.model, device="cpu")
    model.load_replay_buffer(args.buffer)
    buffer = model.high_replay_buffer
    half = buffer.to_torch(buffer.goal_spec.half_range)
    actor = model.policy.actor
    print(f"{args.model}: {model.num_timesteps} steps, {buffer.size()} windows in the buffer")

    windows = buffer.sample_windows(args.windows)
    parts = (windows.low_states, windows.state_goal_dims, windows.window_actions, windows.window_lengths)
    candidates = correction_candidates(
        windows.goals, windows.final_goal_dims - windows.state_goal_dims[:, 0], half,
        model.n_correction_samples, model.correction_std_scale, th.Generator().manual_seed(0),
    )  # fmt: skip
    with th.no_grad():
        exact = candidate_log_probs(actor, *parts, candidates)
        rough = candidate_log_probs(actor, *parts, candidates, "bfloat16")
    chosen = exact.argmax(dim=0)
    error = (rough - exact).abs()
    print(
        f"plain bfloat16: float32's candidate on {100 * float((rough.argmax(dim=0) == chosen).float().mean()):.1f}% of "
        f"{args.windows} windows; score error mean {float(error.mean()):.3f}, max {float(error.max()):.2f} "
        f"(scores' mean best {float(exact.max(dim=0).values.mean()):.2f})"
    )

    def correct(samples: object, dtype: str) -> th.Tensor:
        return off_policy_correction(
            actor, samples.low_states, samples.state_goal_dims, samples.window_actions, samples.window_lengths,
            samples.goals, samples.final_goal_dims, half, model.n_correction_samples, model.correction_std_scale,
            generator=th.Generator().manual_seed(0), dtype=dtype,
        )[1]  # fmt: skip

    agree = float((correct(windows, "float32") == correct(windows, "bfloat16")).float().mean())
    print(f'correction_dtype="bfloat16": float32\'s candidate on {100 * agree:.1f}% of {args.windows} windows')
    batch = buffer.sample_windows(args.batch_size)
    for dtype in ("float32", "bfloat16"):
        correct(batch, dtype)
        start = time.perf_counter()
        for _ in range(10):
            correct(batch, dtype)
        print(f"  a batch of {args.batch_size} windows, {dtype}: {100 * (time.perf_counter() - start):.1f} ms")


if __name__ == "__main__":
    main()
