"""
HIRO's off-policy correction (Nachum et al., 2018, section 3.3, eq. (5) and appendix C.2).

A stored high-level transition ``(s_t, g_t, sum R, s_{t+c})`` was collected by an older low-level
policy. Before the high level learns from it, ``g_t`` is relabelled with the goal ``g~`` that makes
the stored low-level actions most likely under the *current* low-level policy::

    log mu_lo(a_{t:t+c-1} | s_{t:t+c-1}, g~_{t:t+c-1})
        ∝ -1/2 sum_i || a_i - mu_lo(s_i, g~_i) ||^2 + const                  (eq. 5)

with ``g~_i`` carried through the window by the goal transition h, so that
``g~_i = g~ + s_t - s_{t+i}``. The release uses 10 candidates: the original goal,
``s_{t+c} - s_t`` and 8 samples from ``N(s_{t+c} - s_t, (0.5 * half_range)^2)``, all clipped to the
goal range; actions are compared in units of the action half-range.

Every candidate of every transition at every step goes through the low-level actor in one batched
call: ``K x B x c`` rows, no Python loop.

Two variants the paper compares against (``HIRO(correction=...)``):

- ``"fun"``: FuN's transition policy gradient (appendix, "Benchmark Details, FuN"): the goal is
  replaced by ONE sample of ``N(s_{t+c} - s_t, (0.1 * half_range)^2)``, clipped to the goal range,
  without looking at the low-level policy (:func:`fun_transition_goals`).
- ``"importance"``: importance-based action relabelling (appendix A, eq. "imp_act_reb"): over the
  same 10 candidates, ``argmin (sum_i log mu_lo(a_i|s_i,g~_i) - log mu_beta(a_i|s_i,g_i))^2``, the
  candidate whose importance weight w.r.t. the behaviour policy that collected the window is closest
  to 1 (``behaviour_log_probs`` of :func:`off_policy_correction`).
"""

from __future__ import annotations

from collections.abc import Callable

import torch as th

from sb3_hiro.goals import goal_transition

#: The correction methods of :class:`sb3_hiro.HIRO` (``None`` is the no-correction ablation).
CORRECTIONS = ("sampling", None, "fun", "importance")

#: the dtypes the correction's low-level actor pass may run in (``HIRO(correction_dtype=...)``)
CORRECTION_DTYPES = ("float32", "bfloat16")

#: std of FuN's transition-policy-gradient goal, in units of the goal half-range (paper appendix: 0.1)
FUN_STD_SCALE = 0.1


def fun_transition_goals(
    achieved_change: th.Tensor,
    half_range: th.Tensor,
    std_scale: float = FUN_STD_SCALE,
    generator: th.Generator | None = None,
) -> th.Tensor:
    """
    FuN's transition policy gradient as the paper's appendix runs it: replace ``g_t`` by one sample of
    ``N(s_{t+c} - s_t, (std_scale * half_range)^2)`` per dim, clipped to the goal range. The high
    level is thus trained as if the low level reached (a neighbourhood of) its goals.

    :param achieved_change: s_{t+c} - s_t on the goal dims, shape (B, G)
    :param half_range: goal half-range, shape (G,)
    :param std_scale: the std in units of ``half_range`` (the paper: 0.1)
    :param generator: torch random generator for the sample
    :return: the relabelled goals, shape (B, G)
    """
    noise = th.randn(achieved_change.shape, generator=generator, device=achieved_change.device, dtype=achieved_change.dtype)
    goals = achieved_change + noise * (std_scale * half_range)
    return th.maximum(th.minimum(goals, half_range), -half_range)


def correction_candidates(
    original_goals: th.Tensor,
    achieved_change: th.Tensor,
    half_range: th.Tensor,
    n_samples: int = 8,
    std_scale: float = 0.5,
    generator: th.Generator | None = None,
) -> th.Tensor:
    """
    The candidate goals of the correction, all clipped to the goal range.

    :param original_goals: g_t, shape (B, G)
    :param achieved_change: s_{t+c} - s_t on the goal dims, shape (B, G)
    :param half_range: goal half-range, shape (G,)
    :param n_samples: number of Gaussian samples around ``achieved_change`` (the release: 8)
    :param std_scale: their standard deviation in units of ``half_range`` (the release: 0.5)
    :param generator: torch random generator for the samples
    :return: candidates, shape (2 + n_samples, B, G): index 0 is the original goal, 1 the achieved change
    """
    noise = th.randn(
        (n_samples, *achieved_change.shape),
        generator=generator,
        device=achieved_change.device,
        dtype=achieved_change.dtype,
    )
    samples = achieved_change + noise * (std_scale * half_range)
    candidates = th.cat([original_goals.unsqueeze(0), achieved_change.unsqueeze(0), samples], dim=0)
    return th.maximum(th.minimum(candidates, half_range), -half_range)


def candidate_log_probs(
    low_actor: Callable[[th.Tensor], th.Tensor],
    low_states: th.Tensor,
    state_goal_dims: th.Tensor,
    actions: th.Tensor,
    lengths: th.Tensor,
    candidates: th.Tensor,
    dtype: str = "float32",
) -> th.Tensor:
    """
    The log-probability (up to a constant and a factor 1/2) of each window's stored actions under
    the low-level actor, for each candidate goal: eq. (5) of the paper.

    :param low_actor: the current low-level actor, mapping ``[state, goal]`` rows to actions in [-1, 1]
    :param low_states: the low level's view of s_t .. s_{t+c-1}, shape (B, c, S)
    :param state_goal_dims: the goal dims of s_t .. s_{t+c-1}, shape (B, c, G)
    :param actions: the stored low-level actions a_t .. a_{t+c-1}, scaled to [-1, 1]
        (i.e. divided by the action half-range), shape (B, c, A)
    :param lengths: number of valid steps of each window (episodes can end mid-window), shape (B,)
    :param candidates: candidate goals, shape (K, B, G)
    :param dtype: ``"float32"``, or ``"bfloat16"``: the actor's pass (its matrix products, almost all the
        correction's work) runs under bfloat16 autocast, the scores are summed in float32
    :return: scores ``-sum_i ||a_i - mu_lo(s_i, g~_i)||^2``, shape (K, B)
    """
    n_candidates, batch_size, _goal_dim = candidates.shape
    c = low_states.shape[1]
    # g~_i = h rolled from s_t: g~ + s_t - s_{t+i}
    rolled_goals = goal_transition(state_goal_dims[:, :1].unsqueeze(0), candidates.unsqueeze(2), state_goal_dims.unsqueeze(0))
    inputs = th.cat([low_states.unsqueeze(0).expand(n_candidates, -1, -1, -1), rolled_goals], dim=-1)
    rows = inputs.reshape(n_candidates * batch_size * c, -1)
    if dtype == "bfloat16":
        with th.autocast(device_type=rows.device.type, dtype=th.bfloat16):
            predicted = low_actor(rows)
        predicted = predicted.float()
    else:
        predicted = low_actor(rows)
    predicted = predicted.reshape(n_candidates, batch_size, c, -1)
    squared_error = ((actions.unsqueeze(0) - predicted) ** 2).sum(-1)
    valid = th.arange(c, device=lengths.device).unsqueeze(0) < lengths.unsqueeze(1)
    return -(squared_error * valid).sum(-1)


def off_policy_correction(
    low_actor: Callable[[th.Tensor], th.Tensor],
    low_states: th.Tensor,
    state_goal_dims: th.Tensor,
    actions: th.Tensor,
    lengths: th.Tensor,
    original_goals: th.Tensor,
    final_goal_dims: th.Tensor,
    half_range: th.Tensor,
    n_samples: int = 8,
    std_scale: float = 0.5,
    generator: th.Generator | None = None,
    behaviour_log_probs: th.Tensor | None = None,
    dtype: str = "float32",
) -> tuple[th.Tensor, th.Tensor]:
    """
    Relabel high-level goals with the candidate that best explains the stored low-level actions.

    With ``behaviour_log_probs`` (the importance-based variant of the appendix), the winner is instead
    the candidate whose log-probability is closest to the behaviour policy's,
    ``argmin_k (score_k - behaviour_log_probs)^2``: an importance weight as close to 1 as possible.

    :param low_actor: the current low-level actor, mapping ``[state, goal]`` rows to actions in [-1, 1]
    :param low_states: the low level's view of s_t .. s_{t+c-1}, shape (B, c, S)
    :param state_goal_dims: the goal dims of s_t .. s_{t+c-1}, shape (B, c, G)
    :param actions: stored low-level actions scaled to [-1, 1], shape (B, c, A)
    :param lengths: valid steps per window, shape (B,)
    :param original_goals: the stored goals g_t, shape (B, G)
    :param final_goal_dims: the goal dims of s_{t+c} (the state after the window's last step), shape (B, G)
    :param half_range: goal half-range, shape (G,)
    :param n_samples: number of Gaussian candidates (the release: 8)
    :param std_scale: their standard deviation in units of ``half_range`` (the release: 0.5)
    :param generator: torch random generator for the Gaussian candidates
    :param behaviour_log_probs: ``-sum_i ||a_i - mu_beta(s_i, g_i)||^2`` of each window under the
        policy that collected it (same units as the scores), shape (B,); ``None``: the paper's argmax
    :param dtype: ``"float32"``, or ``"bfloat16"``: all candidates are ranked under bfloat16 autocast and
        the close calls decided in float32 (:func:`_bfloat16_choice`)
    :return: the corrected goals (B, G) and the index of the winning candidate (B,)
        (0: the original goal, 1: s_{t+c} - s_t, 2..: a Gaussian sample)
    """
    achieved_change = final_goal_dims - state_goal_dims[:, 0]
    candidates = correction_candidates(original_goals, achieved_change, half_range, n_samples, std_scale, generator)
    window = (low_states, state_goal_dims, actions, lengths)
    with th.no_grad():
        if dtype == "bfloat16":
            best = _bfloat16_choice(low_actor, window, candidates, behaviour_log_probs)
        else:
            scores = candidate_log_probs(low_actor, *window, candidates)
            if behaviour_log_probs is None:
                best = scores.argmax(dim=0)
            else:
                best = importance_relabelling_choice(scores, behaviour_log_probs)
    corrected = candidates.gather(0, best.view(1, -1, 1).expand(1, -1, candidates.shape[-1])).squeeze(0)
    return corrected, best


#: candidates of each window that the ``"bfloat16"`` correction scores again in float32
BFLOAT16_RESCORED = 3


def _bfloat16_choice(
    low_actor: Callable[[th.Tensor], th.Tensor],
    window: tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor],
    candidates: th.Tensor,
    behaviour_log_probs: th.Tensor | None,
) -> th.Tensor:
    """
    The correction's choice with the candidates ranked in bfloat16 and the close calls decided in float32.

    bfloat16 keeps 8 bits of mantissa: two candidates whose float32 scores differ by less than its
    rounding error can swap. So:

    1. all ``K`` candidates are scored under bfloat16 autocast (about a third of the float32 pass);
    2. the best ``BFLOAT16_RESCORED`` of each window are scored again in float32; the gap between their
       two scores is that window's measured bfloat16 error;
    3. a window where another candidate's bfloat16 score is within twice that error of the float32 best
       (a close call) has all its candidates scored in float32.

    Equal float32 scores go to the lower candidate index, as ``argmax`` does. A low level that ignores
    its goals makes every window a close call, and the cost that of the float32 correction.

    :param low_actor: the current low-level actor
    :param window: ``(low_states, state_goal_dims, actions, lengths)`` as in :func:`candidate_log_probs`
    :param candidates: candidate goals, shape (K, B, G)
    :param behaviour_log_probs: as in :func:`off_policy_correction`
    :return: the index of the winning candidate, shape (B,)
    """

    def merit(scores: th.Tensor, rows: th.Tensor | slice = slice(None)) -> th.Tensor:  # what the choice maximises
        if behaviour_log_probs is None:
            return scores
        return -((scores - behaviour_log_probs[rows].unsqueeze(0)) ** 2)

    n_candidates, _batch_size, goal_dim = candidates.shape
    rough = merit(candidate_log_probs(low_actor, *window, candidates, "bfloat16"))
    top = rough.topk(min(BFLOAT16_RESCORED, n_candidates), dim=0).indices.sort(dim=0).values
    top_candidates = candidates.gather(0, top.unsqueeze(-1).expand(-1, -1, goal_dim))
    exact = merit(candidate_log_probs(low_actor, *window, top_candidates))
    best_exact, best_in_top = exact.max(dim=0)
    best = top.gather(0, best_in_top.unsqueeze(0)).squeeze(0)
    error = (rough.gather(0, top) - exact).abs().amax(dim=0)
    others = th.ones_like(rough, dtype=th.bool).scatter_(0, top, False)
    close = ((rough >= (best_exact - 2 * error).unsqueeze(0)) & others).any(dim=0)
    if bool(close.any()):
        rows = close.nonzero().squeeze(1)
        scores = candidate_log_probs(low_actor, *(part[rows] for part in window), candidates[:, rows])
        best = best.index_copy(0, rows, merit(scores, rows).argmax(dim=0))
    return best


def importance_relabelling_choice(scores: th.Tensor, behaviour_log_probs: th.Tensor) -> th.Tensor:
    """
    Importance-based action relabelling, appendix A of the paper:
    ``g~ = argmin_g (sum_i log mu_lo(a_i|s_i,g_i) - log mu_beta(a_i|s_i,g_i))^2``.

    Both log-probabilities are Gaussian with the same (exploration) covariance, so the constants
    cancel in the log-ratio and the common factor 1/(2 sigma^2) does not change the argmin: the
    log-ratio is taken on the scores of eq. (5), ``-sum_i ||a_i - mu(s_i, g_i)||^2``.

    :param scores: the current policy's scores of each candidate, shape (K, B)
    :param behaviour_log_probs: the behaviour policy's score of each window, shape (B,)
    :return: the index of the winning candidate, shape (B,)
    """
    return ((scores - behaviour_log_probs.unsqueeze(0)) ** 2).argmin(dim=0)
