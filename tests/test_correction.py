import numpy as np
import pytest
import torch as th

from sb3_hiro import candidate_log_probs, correction_candidates, off_policy_correction
from sb3_hiro.buffers import HierarchicalReplayBuffer
from sb3_hiro.goals import GoalSpec

B, C, S, G, A = 6, 4, 5, 2, 3


def make_actor(seed: int = 0) -> th.nn.Module:
    th.manual_seed(seed)
    return th.nn.Sequential(th.nn.Linear(S + G, 16), th.nn.ReLU(), th.nn.Linear(16, A), th.nn.Tanh())


def random_window(seed: int = 0):
    gen = th.Generator().manual_seed(seed)
    low_states = th.randn(B, C, S, generator=gen)
    state_goal_dims = th.randn(B, C, G, generator=gen)
    actions = th.rand(B, C, A, generator=gen) * 2 - 1
    lengths = th.tensor([C, C, 1, 2, C, 3])
    original = th.rand(B, G, generator=gen) * 2 - 1
    final = th.randn(B, G, generator=gen)
    return low_states, state_goal_dims, actions, lengths, original, final


def reference_log_probs(actor, low_states, state_goal_dims, actions, lengths, candidates):
    """Slow loop over candidates, transitions and steps, written straight from eq. (5)."""
    scores = th.zeros(candidates.shape[:2])
    for k in range(candidates.shape[0]):
        for b in range(candidates.shape[1]):
            goal = candidates[k, b].clone()
            for i in range(int(lengths[b])):
                if i > 0:  # h(s_{i-1}, g_{i-1}, s_i)
                    goal = state_goal_dims[b, i - 1] + goal - state_goal_dims[b, i]
                mu = actor(th.cat([low_states[b, i], goal]).unsqueeze(0))[0]
                scores[k, b] -= ((actions[b, i] - mu) ** 2).sum()
    return scores


def test_batched_scores_equal_a_slow_reference_loop():
    actor = make_actor()
    low_states, sg, actions, lengths, original, final = random_window()
    half = th.tensor([1.0, 2.0])
    candidates = correction_candidates(original, final - sg[:, 0], half, generator=th.Generator().manual_seed(1))
    with th.no_grad():
        fast = candidate_log_probs(actor, low_states, sg, actions, lengths, candidates)
        slow = reference_log_probs(actor, low_states, sg, actions, lengths, candidates)
    th.testing.assert_close(fast, slow, rtol=1e-5, atol=1e-5)


def test_candidates_are_original_then_achieved_change_then_samples_all_clipped():
    original = th.tensor([[0.5, -0.5]])
    achieved = th.tensor([[5.0, 0.1]])  # outside the range on dim 0
    half = th.tensor([1.0, 1.0])
    cands = correction_candidates(original, achieved, half, n_samples=200, generator=th.Generator().manual_seed(0))
    assert cands.shape == (202, 1, 2)
    th.testing.assert_close(cands[0], original)
    th.testing.assert_close(cands[1], th.tensor([[1.0, 0.1]]))  # the achieved change, clipped too
    assert bool((cands.abs() <= half).all())
    # the samples spread around the achieved change with std 0.5 * half_range
    assert 0.35 < float(cands[2:, 0, 1].std()) < 0.65


def test_correction_keeps_the_original_goal_when_actions_came_from_the_current_policy():
    actor = make_actor()
    low_states, sg, _, lengths, original, final = random_window()
    # actions the current low-level policy takes, without noise, for the original goal rolled by h
    rolled = sg[:, :1] + original.unsqueeze(1) - sg
    with th.no_grad():
        actions = actor(th.cat([low_states, rolled], -1))
    corrected, best = off_policy_correction(
        actor,
        low_states,
        sg,
        actions,
        lengths,
        original,
        final,
        th.tensor([1.0, 1.0]),
        generator=th.Generator().manual_seed(0),
    )
    assert bool((best == 0).all())
    th.testing.assert_close(corrected, original)


def test_partial_windows_ignore_the_steps_past_their_length():
    actor = make_actor()
    low_states, sg, actions, lengths, original, final = random_window()
    half = th.tensor([1.0, 1.0])
    cands = correction_candidates(original, final - sg[:, 0], half, generator=th.Generator().manual_seed(0))
    garbage_actions, garbage_states = actions.clone(), low_states.clone()
    for b, n in enumerate(lengths.tolist()):
        garbage_actions[b, n:] = 123.0
        garbage_states[b, n:] = -99.0
    with th.no_grad():
        clean = candidate_log_probs(actor, low_states, sg, actions, lengths, cands)
        dirty = candidate_log_probs(actor, garbage_states, sg, garbage_actions, lengths, cands)
    th.testing.assert_close(clean, dirty)


def test_buffer_wraps_around_and_samples_corrected_goals_in_range():
    from gymnasium import spaces

    obs_space = spaces.Box(-np.inf, np.inf, (4,), dtype=np.float32)
    spec = GoalSpec((0, 1), (2.0, 2.0), hidden_indices=(3,), zeroed_indices=(0,)).resolve(obs_space)
    buf = HierarchicalReplayBuffer(5, obs_space, spec.goal_space(), device="cpu", c=3, low_action_dim=2, goal_spec=spec)
    th.manual_seed(0)
    buf.set_low_level_actor(th.nn.Sequential(th.nn.Linear(3 + 2, 2), th.nn.Tanh()))

    def add(k, start):
        ids = np.arange(start, start + k, dtype=np.float32)
        buf.add(
            obs=np.repeat(ids[:, None], 4, 1),
            next_obs=np.repeat(ids[:, None], 4, 1) + 0.5,
            goals=np.full((k, 2), 0.1, dtype=np.float32),
            reward=ids,
            done=np.zeros(k),
            timeouts=np.zeros(k),
            window_observations=np.zeros((k, 3, 4)),
            window_actions=np.zeros((k, 3, 2)),
            window_lengths=np.full(k, 3),
        )

    for sample in (buf.sample, buf.sample_windows):
        with pytest.raises(ValueError, match="Cannot sample from an empty HierarchicalReplayBuffer"):
            sample(4)
    add(3, 0)
    assert buf.size() == 3 and buf.pos == 3 and not buf.full
    add(4, 3)  # 7 windows into 5 slots: the oldest two are overwritten
    assert buf.full and buf.pos == 2 and buf.size() == 5
    np.testing.assert_array_equal(buf.rewards[:, 0], [5, 6, 2, 3, 4])
    sample = buf.sample(64)
    assert sample.actions.shape == (64, 2)
    assert bool((sample.actions.abs() <= 1.0).all())  # scaled corrected goals
    assert set(buf.last_correction_stats) == {"original_goal_rate", "achieved_change_rate", "mean_shift"}


def test_bfloat16_choice_equals_float32_when_every_candidate_is_rescored():
    """With at most BFLOAT16_RESCORED candidates the float32 rescoring sees them all: same winner, both rules."""
    from sb3_hiro.correction import BFLOAT16_RESCORED

    actor = make_actor()
    low_states, sg, actions, lengths, original, final = random_window()
    half = th.tensor([1.0, 2.0])
    behaviour = -th.rand(B) * 4
    for behaviour_log_probs in (None, behaviour):
        kwargs = dict(n_samples=BFLOAT16_RESCORED - 2, behaviour_log_probs=behaviour_log_probs)
        fp32, bf16 = (
            off_policy_correction(
                actor, low_states, sg, actions, lengths, original, final, half,
                generator=th.Generator().manual_seed(3), dtype=dtype, **kwargs,
            )
            for dtype in ("float32", "bfloat16")
        )  # fmt: skip
        th.testing.assert_close(bf16[1], fp32[1])
        th.testing.assert_close(bf16[0], fp32[0])


def test_bfloat16_correction_agrees_with_float32_on_a_trained_model():
    """The bfloat16 correction picks float32's candidate on >= 99 % of the windows of a model that has learned."""
    from sb3_hiro import HIRO

    model = HIRO(
        "MlpPolicy",
        "PointMaze-v0",
        learning_starts=1000,
        buffer_size=20_000,
        high_buffer_size=2_000,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=0,
        device="cpu",
    )
    model.learn(6000)
    buffer = model.high_replay_buffer
    windows = buffer.sample_windows(2000)
    half = buffer.to_torch(buffer.goal_spec.half_range)
    chosen = {}
    for dtype in ("float32", "bfloat16"):
        _, chosen[dtype] = off_policy_correction(
            model.policy.actor,
            windows.low_states,
            windows.state_goal_dims,
            windows.window_actions,
            windows.window_lengths,
            windows.goals,
            windows.final_goal_dims,
            half,
            generator=th.Generator().manual_seed(0),
            dtype=dtype,
        )
    agreement = float((chosen["float32"] == chosen["bfloat16"]).float().mean())
    assert agreement >= 0.99, agreement


def test_correction_dtype_is_checked_and_kept_by_save_and_load(tmp_path):
    import pytest

    from sb3_hiro import HIRO

    with pytest.raises(ValueError, match=r"correction_dtype='float16'.*'float32', 'bfloat16'"):
        HIRO("MlpPolicy", "PointMaze-v0", correction_dtype="float16")
    model = HIRO(
        "MlpPolicy",
        "PointMaze-v0",
        correction_dtype="bfloat16",
        learning_starts=50,
        buffer_size=500,
        high_buffer_size=100,
        batch_size=16,
        policy_kwargs=dict(net_arch=[16]),
        seed=0,
        device="cpu",
    )
    model.learn(300)
    assert model.high_replay_buffer.correction_dtype == "bfloat16"
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffers")
    loaded = HIRO.load(tmp_path / "model", env=model.get_env(), device="cpu")
    assert loaded.correction_dtype == "bfloat16"
    loaded.load_replay_buffer(tmp_path / "buffers")
    assert loaded.high_replay_buffer.correction_dtype == "bfloat16"
    loaded.learn(100, reset_num_timesteps=False)
