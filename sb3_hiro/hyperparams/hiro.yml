# HIRO (Nachum et al., 2018) hyperparameters for rl-zoo3: `python -m sb3_hiro.train --algo hiro --env <ID>`.
# One entry per registered task (name and its HIRO alias); no `default` entry on purpose, so an
# unknown env fails with rl-zoo3's own error. Noise scales are absolute (units of each level's action).

# The paper's settings (the authors' release, hiro_orig): ant torques +-30, goals = the ant's 15 qpos dims.
AntMaze-v0: &ant
  n_timesteps: !!float 1e7
  policy: MlpPolicy
  goal_space: full
  c: 10
  learning_rate: !!float 1e-3         # critics, both levels
  actor_learning_rate: !!float 1e-4   # actors, both levels
  buffer_size: 200000
  high_buffer_size: 200000
  learning_starts: 2500
  batch_size: 100
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  high_train_freq: 10
  high_gradient_steps: 1
  policy_delay: 2
  target_policy_noise: 0.2
  target_noise_clip: 0.5
  exploration_noise: 1.0              # env action units (+-30)
  high_exploration_noise: 1.0         # goal units (x, y +-10)
  reward_scale: 0.1
  correction: sampling
  n_correction_samples: 8
  correction_std_scale: 0.5
  critic_loss: huber
  policy_kwargs: "dict(net_arch=[300, 300])"

AntMazeHIRO-v0: *ant
AntPush-v0: *ant
AntPushHIRO-v0: *ant
AntFall-v0: *ant
AntFallHIRO-v0: *ant
AntGather-v0: *ant
AntGatherHIRO-v0: *ant

# The point tasks, sized for a CPU (benchmarks/learning.py, docs/RESULTS.md).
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
  # (docs/RESULTS.md, "the release's high-level actor rate, and target noise per dim")
  # goal_half_range: the env's +-5; at +-2 (what c = 10 steps reach) the low level leaves 0.4 of a +-2
  # move, not 0.7, but seed 0 did not succeed (docs/RESULTS.md, "goals within reach")
  high_exploration_noise: 1.0         # 20 % of the goal half-range
  reward_scale: 0.1
  correction: sampling
  policy_kwargs: "dict(net_arch=[64, 64])"

PointMazeHIRO-v0: *point
PointPush-v0: *point
PointPushHIRO-v0: *point
PointFall-v0: *point
PointFallHIRO-v0: *point

# Gymnasium-Robotics' goal-conditioned mazes (pip install "sb3-hiro[robotics]"; train with
# --gym-packages gymnasium_robotics). Dict observations: the high level reads the whole dict
# (MultiInputPolicy), the goals live in achieved_goal (x, y), relative, with a range of half the maze's
# size; the low level reads observation (the point's x, y zeroed) and the goal. SuccessInfo reports the
# env's info["success"] as the is_success that the evaluation reads. Settings of the point tasks above.
PointMaze_UMaze-v3: &robotics_point
  n_timesteps: !!float 3e5
  policy: MultiInputPolicy
  env_wrapper: sb3_hiro.dict_obs.SuccessInfo
  c: 10
  learning_rate: !!float 1e-3
  actor_learning_rate: !!float 1e-3
  buffer_size: 200000
  high_buffer_size: 200000
  learning_starts: 5000
  batch_size: 100
  tau: 0.005
  gamma: 0.99
  exploration_noise: 0.3              # 30 % of the point's force range +-1
  high_exploration_noise: 0.5         # 20 % of the UMaze's goal half-range 2.5
  reward_scale: 0.1
  correction: sampling
  policy_kwargs: "dict(net_arch=[64, 64])"

PointMaze_UMazeDense-v3: *robotics_point

# The release's ant settings, on Gymnasium's ant (torques +-1, gear 150): noise 10 % of the range
AntMaze_UMaze-v5: &robotics_ant
  n_timesteps: !!float 1e7
  policy: MultiInputPolicy
  env_wrapper: sb3_hiro.dict_obs.SuccessInfo
  c: 10
  learning_rate: !!float 1e-3
  actor_learning_rate: !!float 1e-4
  buffer_size: 200000
  high_buffer_size: 200000
  learning_starts: 2500
  batch_size: 100
  tau: 0.005
  gamma: 0.99
  exploration_noise: 0.1
  high_exploration_noise: 1.0         # 10 % of the UMaze's goal half-range 10
  reward_scale: 0.1
  correction: sampling
  policy_kwargs: "dict(net_arch=[300, 300])"

AntMaze_UMazeDense-v5: *robotics_ant
