"""
Denormal floats in a trained HIRO model, and what they cost an Adam step on this CPU.

A float32 below 1.2e-38 in magnitude (not 0) is denormal, and x86 CPUs compute on denormals many
times more slowly unless they are flushed to zero. Adam's moment estimates of a unit whose gradient
stays near 0 decay geometrically through that range. This prints, for a saved model, the share of
denormal values in each level's parameters and Adam states, then times a fused Adam step on
[300, 300]-sized parameters whose states are normal or denormal, with and without flushing
(``torch.set_flush_denormal``, what ``HIRO(flush_denormal=True)`` does during ``learn``).

Usage::

    python benchmarks/speed/denormals.py --model results/pointmaze_1m/checkpoints/hiro_seed0_step200000.zip
"""

from __future__ import annotations

import argparse
import time

import torch as th

from sb3_hiro import HIRO

TINY = th.finfo(th.float32).tiny


def denormal_share(tensors: list[th.Tensor]) -> tuple[int, int]:
    """(denormal values, all values) over the floating-point tensors."""
    floats = [t for t in tensors if t.is_floating_point()]
    return sum(int(((t != 0) & (t.abs() < TINY)).sum()) for t in floats), sum(t.numel() for t in floats)


def adam_step_us(denormal_states: bool, flush: bool, steps: int = 200) -> float:
    """Microseconds per fused Adam step on a critic-sized set of parameters."""
    th.set_flush_denormal(flush)
    try:
        generator = th.Generator().manual_seed(0)
        shapes = [(300, 53), (300,), (300, 300), (300,), (1, 300), (1,)] * 2
        params = [th.randn(shape, generator=generator).requires_grad_() for shape in shapes]
        for param in params:
            param.grad = th.randn(param.shape, generator=generator)
        optimizer = th.optim.Adam(params, lr=1e-3, fused=True)
        optimizer.step()
        if denormal_states:  # every state and gradient in the denormal range
            for state in optimizer.state.values():
                state["exp_avg"].fill_(1e-41)
                state["exp_avg_sq"].fill_(1e-40)
            for param in params:
                param.grad.fill_(1e-42)
        start = time.perf_counter()
        for _ in range(steps):
            optimizer.step()
        return 1e6 * (time.perf_counter() - start) / steps
    finally:
        th.set_flush_denormal(False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", help="a saved HIRO model (.zip) whose parameters and Adam states are counted")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    if args.model:
        model = HIRO.load(args.model, device="cpu", custom_objects={"buffer_size": 1, "high_buffer_size": 1})
        print(f"{args.model}, trained {model.num_timesteps} steps: denormal values")
        for level, policy in (("low", model.policy), ("high", model.high_policy)):
            sub, n = denormal_share(list(policy.parameters()))
            print(f"  {level} level, parameters: {sub} of {n} ({100 * sub / n:.1f}%)")
            for part in ("actor", "critic"):
                optimizer = getattr(policy, part).optimizer
                states = [v for state in optimizer.state.values() for v in state.values() if isinstance(v, th.Tensor)]
                sub, n = denormal_share(states)
                print(f"  {level} level, {part}'s Adam states: {sub} of {n} ({100 * sub / max(n, 1):.1f}%)")
    for denormal in (False, True):
        for flush in (False, True):
            us = adam_step_us(denormal, flush)
            states = "denormal" if denormal else "normal"
            print(f"fused Adam step, {states} states, flush {'on' if flush else 'off'}: {us:.0f} us")


if __name__ == "__main__":
    main()
