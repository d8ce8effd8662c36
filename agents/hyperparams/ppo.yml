# PPO for the active-diagnosis task (coopfdi_env.task), one policy shared by the three robots.
# Read by agents/ppo.py (`coopfdi train --algo ppo`); the section used is saved beside each model.
# The shipped baseline (agents/baselines/ppo-baseline) was trained with this section:
#   coopfdi train --algo ppo --timesteps 399360 --seed 0 --out runs/ppo-baseline
# (399360 = 65 PPO updates of 6144 samples.) What was tried, and measured, is in the README.
coopfdi_task:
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
    dagger_rounds: 0        # DAgger rounds after the cloning, probe labels only (1 x 100 tried: lower accuracy)
    dagger_episodes: 100
    bc_coef: 1.0            # the cloning loss stays in every PPO step with this weight (DAPG-style)
  env_kwargs: {}            # keywords of coopfdi_env.task.make_task_parallel_env, for training only
