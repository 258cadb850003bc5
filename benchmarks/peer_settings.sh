# HRAC's PyTorch HIRO's settings as HIRO keyword arguments for `learning.py --set`, in three parts, sourced
# by benchmarks/peer_differences.sh and benchmarks/point_at_scale.sh, each over the Point tasks' earlier
# entry (benchmarks/hiro_point_150k.yml). All three over it make the packaged Point entry of hiro.yml.
# its exploration: both levels' Gaussian noise 1.0 (in the level's units, clipped)
PEER_EXPLORATION="exploration_noise=1.0 high_exploration_noise=1.0"
# all its other settings: the burst update schedule, the time limit as a terminal state, critic weight
# decay, 12 correction candidates, its discounts, actor rate, batch and warm-up
PEER_OTHERS="\"train_freq=(1,'episode')\" gradient_steps=-1 policy_delay=1 handle_timeout_termination=False"
PEER_OTHERS="$PEER_OTHERS critic_weight_decay=1e-4 n_correction_samples=10 gamma=0.95 high_gamma=0.99"
PEER_OTHERS="$PEER_OTHERS actor_learning_rate=1e-4 batch_size=128 learning_starts=500"
# its networks, both levels
PEER_NETS="\"policy_kwargs={'net_arch':[300,300]}\""
