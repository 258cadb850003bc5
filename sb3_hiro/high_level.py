"""
When the high level learns, and where: its update-count schedule, the background job of its correction
and updates (``HIRO(overlap_high_level=True)``), and the thread and denormal settings of ``learn``.

The background job reads copies of the actors as they were at its launch (the state the sequential
schedule would see), and its own random generator, so that a run is deterministic for a given seed.
Its thread lives as long as one ``learn`` call: it ends when ``learn`` returns, raises or is interrupted.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any

import torch as th

#: the name of the background thread of the high level's correction and updates (``overlap_high_level``)
HIGH_LEVEL_THREAD = "hiro-high-level"

Stats = list[dict[str, float]]


def denormals_flushed() -> bool:
    """Whether this thread flushes denormal floats to zero now (torch can set it, not read it)."""
    return bool(th.tensor([1e-39], dtype=th.float32).mul(1.0).item() == 0.0)


@contextmanager
def training_threads(single_thread: bool, flush_denormal: bool) -> Iterator[None]:
    """
    Within the block: one torch thread per op if ``single_thread`` (two threads of small matrix work,
    the main one and the high level's, share the cores better than each with intra-op parallelism),
    and denormal floats flushed to zero if ``flush_denormal``; both restored after.
    """
    n_threads = th.get_num_threads()
    flushing = denormals_flushed()
    if single_thread:
        th.set_num_threads(1)
    if flush_denormal:
        th.set_flush_denormal(True)
    try:
        yield
    finally:
        if single_thread:
            th.set_num_threads(n_threads)
        th.set_flush_denormal(flushing)


def frozen_copy(module: th.nn.Module) -> th.nn.Module:
    """A copy of ``module`` without its optimiser and without gradients, for reading only."""
    clone = copy.deepcopy(module)
    clone.optimizer = None  # type: ignore[assignment]
    return clone.requires_grad_(False)


def copy_parameters(source: th.nn.Module, target: th.nn.Module) -> None:
    """Copy the parameters of ``source`` into ``target`` in place (nothing if they are the same module)."""
    if source is not target:
        with th.no_grad():
            for src, dst in zip(source.parameters(), target.parameters(), strict=True):
                dst.copy_(src)


def high_update_count(
    marker: int | None,
    num_timesteps: int,
    last_rollout_steps: int,
    learning_starts: int,
    high_train_freq: int,
    high_gradient_steps: int,
) -> tuple[int, int]:
    """
    How many high-level updates are due now: ``high_gradient_steps`` per ``high_train_freq`` env steps,
    counted from the warm-up's end.

    :param marker: the env step up to which updates were counted (``None``: none yet)
    :param num_timesteps: the env steps so far
    :param last_rollout_steps: the env steps of the rollout just collected (one step, or a whole episode's burst)
    :param learning_starts: the warm-up's env steps
    :param high_train_freq: env steps between high-level updates
    :param high_gradient_steps: updates per ``high_train_freq`` env steps
    :return: the number of updates, and the new marker
    """
    if marker is None or marker < learning_starts:
        # counted from the start of the rollout just collected
        marker = max(learning_starts, num_timesteps - last_rollout_steps)
    n_updates = (num_timesteps // high_train_freq - marker // high_train_freq) * high_gradient_steps
    return n_updates, num_timesteps


class HighLevelJob:
    """
    Runs the high level's correction and updates, on a background thread (``overlap``) or at once.

    :param overlap: run each job on the background thread, overlapped with what the main thread does next
    :param flush_denormal: flush denormal floats to zero on the background thread
    """

    def __init__(self, overlap: bool, flush_denormal: bool) -> None:
        self.overlap = overlap
        self.flush_denormal = flush_denormal
        self._future: Future | None = None
        self._executor: ThreadPoolExecutor | None = None

    @property
    def running(self) -> bool:
        """Whether a job was started and not joined yet."""
        return self._future is not None

    @property
    def thread_alive(self) -> bool:
        """Whether the background thread exists (between a job's start and the end of ``learn``)."""
        return self._executor is not None

    def _in_thread(self, job: Callable[..., Stats], *args: Any) -> Stats:
        th.set_flush_denormal(self.flush_denormal)  # the setting is per thread
        return job(*args)

    def start(self, job: Callable[..., Stats], *args: Any) -> Stats | None:
        """
        Run ``job(*args)``: on the background thread if ``overlap`` (its statistics come with :meth:`join`),
        else now (its statistics are returned). The previous job must have been joined.
        """
        assert self._future is None, "join() the previous high-level job first"
        if not self.overlap:
            return job(*args)
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix=HIGH_LEVEL_THREAD)
        self._future = self._executor.submit(self._in_thread, job, *args)
        return None

    def join(self) -> Stats:
        """Wait for the running job, if any; its statistics (empty if none), or its exception raised here."""
        future, self._future = self._future, None
        return [] if future is None else future.result()

    def close(self, quiet: bool = False) -> Stats:
        """
        Wait for the running job and end the background thread.

        :param quiet: do not raise the job's exception (``learn`` ends by another one, e.g. an interrupt)
        :return: the job's statistics
        """
        try:
            return self.join()
        except Exception:
            if quiet:
                return []
            raise
        finally:
            executor, self._executor = self._executor, None
            if executor is not None:
                executor.shutdown(wait=True)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_future"] = state["_executor"] = None
        return state
