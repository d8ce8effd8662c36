# PPO for the active-diagnosis task (coopfdi_env.task), one policy shared by the three robots.
# Read by agents/ppo/train.py (`coopfdi train --algo ppo [--section NAME]`); the section used is saved beside each model.
# What was tried, and measured, is in docs/options.md and docs/rl_baseline.md.

# Behaviour cloning of the scripted policy, then PPO with the cloning loss kept (a policy acting from
# observations alone; its figures: docs/rl_baseline.md, "The earlier PPO baselines"):
#   coopfdi train --algo ppo --section coopfdi_task_clone --timesteps 399360 --seed 0 --out runs/ppo-clone
coopfdi_task_clone:
  n_envs: 8                 # parallel team envs inside the VecEnv: 8 x 3 robots = 24 sub-envs
  frame_stack: 4            # the policy sees its last 4 observations (SB3 VecFrameStack)
  policy: MlpPolicy
  n_steps: 256              # per sub-env and rollout: 24 x 256 = 6144 samples
  batch_size: 1024
  n_epochs: 5
  learning_rate: 3.0e-5     # small: fine-tuning from the warm start below
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [256, 256]
    log_std_init: -1.6      # std 0.2: explores without breaking the warm-started meetings
    activation_fn: tanh
  warm_start:               # behaviour cloning of agents/scripted.py before PPO (episodes 0: none)
    episodes: 300           # scripted team episodes on training-range seeds
    epochs: 60
    batch_size: 1024
    learning_rate: 1.0e-3
    probe_weight: 10.0      # the rare probe requests weigh this much more
    dagger_rounds: 0        # DAgger rounds after the cloning, probe labels only (0: none; docs/rl_baseline.md)
    dagger_episodes: 100
    bc_coef: 1.0            # the cloning loss stays in every PPO step with this weight (DAPG-style)
  env_kwargs: {}            # keywords of coopfdi_env.task.make_task_parallel_env, for training only

# The shipped baseline (agents/baselines/ppo-baseline, the default section): PPO from scratch on the
# option layer (coopfdi_env.task.options): every 1 s each robot chooses one of 7 closed-loop behaviours;
# no residual, no cloning, no scripted policy at run time. 1 s decisions, the task's meeting shaping on
# for training (+1 per completed meeting with a new partner), an undiagnosed fault costing 0.05 per
# step in training (the task scores 0.02), 540000 decisions, no action masks (how these were chosen:
# docs/options.md, "How the configuration was chosen", "ppo-baseline" and "The fourth round").
#   coopfdi train --algo ppo --timesteps 540000 --seed 0 --out runs/ppo-baseline
# (540000 decisions = 375 rollouts of 1440; 30 decisions per 30 s episode.)
coopfdi_options: &options
  n_envs: 8                 # parallel team envs: 8 x 3 robots = 24 sub-envs (one policy shared by the robots)
  policy: MlpPolicy
  n_steps: 60               # decisions per sub-env and rollout (2 episodes): 24 x 60 = 1440 samples
  batch_size: 360
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.96               # per decision (1 s): a horizon of about 25 s
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [128, 128]
    activation_fn: tanh
  options: {decision_steps: 10}
  env_kwargs:
    rewards: {meeting: 1.0, undiagnosed_per_step: -0.05}  # training only: evaluation scores the task's own terms

# The configuration shipped before (docs/options.md, "The fourth round"): the task's own 0.02 per
# undiagnosed step, which left a robot meeting for the shaping while its own wheel alarm waited.
coopfdi_options_undiag02:
  <<: *options
  env_kwargs:
    rewards: {meeting: 1.0}

# Ablation: the same with a centralised critic (MAPPO-style; agents/ppo/central.py): the critic reads the
# whole team's decision-level observations, the actor its robot's only.
#   coopfdi train --algo ppo --section coopfdi_options_central --timesteps 270000 --seed 0 --out runs/ppo-options-central
coopfdi_options_central:
  n_envs: 8
  policy: MlpPolicy
  n_steps: 60
  batch_size: 360
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.96
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [128, 128]
    activation_fn: tanh
  options: {decision_steps: 10}
  central_critic: true
  env_kwargs:
    rewards: {meeting: 1.0}

# Ablations of the configuration shipped before (their figures: docs/options.md, "ppo-baseline"): the
# same with the option layer's action masks (sb3-contrib MaskablePPO; coopfdi_env.task.options.OptionDriver.action_masks), with a wrong
# isolation costing 20 in training (the task scores 5), and both.
coopfdi_options_masked:
  <<: *options
  maskable: true
  env_kwargs:
    rewards: {meeting: 1.0}
coopfdi_options_wrong20:
  <<: *options
  env_kwargs:
    rewards: {meeting: 1.0, wrong_isolation: -20.0}
coopfdi_options_masked_wrong20:
  <<: *options
  maskable: true
  env_kwargs:
    rewards: {meeting: 1.0, wrong_isolation: -20.0}
