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

# The point tasks: the settings of a peer HIRO (the PyTorch HIRO of HRAC's authors) with its [300, 300]
# networks, which solve PointMaze-v0 on 3 of 3 seeds at 1M steps (success 0.9-1.0 at each seed's last
# 3 evaluations; docs/results_point.md, "PointMaze-v0"), where the earlier entry
# (benchmarks/hiro_point_150k.yml: [64, 64], the release's update schedule) ended every run at 0.0-0.1.
# PointPush and PointFall share it; their runs at scale are in "PointPush and PointFall at scale".
# Point actions: speed +-1 (the release moves 0.2 * speed per step), turn +-0.25; goals: x, y +-5
# (the point's mazes have 4 x 4 cells).
PointMaze-v0: &point
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  goal_space: xy
  c: 10
  learning_rate: !!float 1e-3         # critics, both levels
  actor_learning_rate: !!float 1e-4   # actors, both levels
  buffer_size: 200000
  high_buffer_size: 200000
  learning_starts: 500
  batch_size: 128
  tau: 0.005
  gamma: 0.95                         # the low level's
  high_gamma: 0.99
  train_freq: [1, "episode"]          # the peer's schedule: at each episode's end, as many low-level
  gradient_steps: -1                  # updates as the episode had steps, and one high-level update per
  high_train_freq: 10                 # 10 of them
  policy_delay: 1
  handle_timeout_termination: false   # the time limit is a terminal state, as in the peer
  critic_weight_decay: !!float 1e-4
  n_correction_samples: 10            # 12 candidates
  exploration_noise: 1.0              # the peer's, clipped to the point's +-1 / +-0.25 actions
  high_exploration_noise: 1.0         # 20 % of the goal half-range
  reward_scale: 0.1
  correction: sampling
  policy_kwargs: "dict(net_arch=[300, 300])"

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
# (sb3_hiro_envs.robotics.ActuatorGear gives the ant the release's torques, gear 30, and ReleaseAnt the release's
# whole ant, with its 0.1 s step; neither is applied here until it is shown to help: docs/RESULTS.md, "The ant's
# low level on AntMaze_UMaze-v5")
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
