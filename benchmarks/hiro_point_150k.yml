# The Point tasks' entry of sb3_hiro/hyperparams/hiro.yml before a peer HIRO's settings replaced it
# (the packaged entry of the PointMaze experiments of docs/results_point.md that give no --conf-file of their
# own are this one, at their commits). Kept so that those experiments' commands, given
# `--conf-file benchmarks/hiro_point_150k.yml`, still run what they ran, and as the base that
# benchmarks/peer_differences.sh and benchmarks/point_at_scale.sh put the peer's settings on.
# Format: hiro.yml's (rl-zoo3's); `python -m sb3_hiro.train -conf benchmarks/hiro_point_150k.yml` takes it too.

# The point tasks, sized for a CPU (benchmarks/learning.py, docs/results_point.md).
# Point actions: speed +-1 (the release moves 0.2 * speed per step), turn +-0.25; goals: x, y +-5
# (the point's mazes have 4 x 4 cells). A longer uniform warm-up, a 10x larger actor learning rate
# and 30 % exploration noise let the low level learn to steer within the first 20k steps
# (with the Ant's 1e-4 and 10 % noise it had not moved towards its subgoals after 30k steps).
PointMaze-v0: &point
  n_timesteps: !!float 1.5e5
  policy: MlpPolicy
  goal_space: xy
  c: 10
  learning_rate: !!float 1e-3
  actor_learning_rate: !!float 1e-3
  buffer_size: 200000
  high_buffer_size: 200000
  learning_starts: 5000
  batch_size: 100
  tau: 0.005
  gamma: 0.99
  exploration_noise: [0.3, 0.075]     # 30 % of the action half-range, per dim
  # target_policy_noise / target_noise_clip: the release's absolute 0.2 / 0.5 (HIRO's default), 80 % of
  # the turn range; per dim [0.2, 0.05] / [0.5, 0.125] was no better on seed 0
  # (docs/results_point.md, "What was tried on PointMaze")
  # goal_half_range: the env's +-5; at +-2 (what c = 10 steps reach) the low level leaves 0.4 of a +-2
  # move, not 0.7, but seed 0 did not succeed (docs/results_point.md, "What was tried on PointMaze")
  high_exploration_noise: 1.0         # 20 % of the goal half-range
  reward_scale: 0.1
  correction: sampling
  policy_kwargs: "dict(net_arch=[64, 64])"

PointMazeHIRO-v0: *point
PointPush-v0: *point
PointPushHIRO-v0: *point
PointFall-v0: *point
PointFallHIRO-v0: *point
