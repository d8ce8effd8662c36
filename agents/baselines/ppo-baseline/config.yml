args:
  timesteps: 3600000
  seed: 0
  out: /tmp/fit/train/ppo
  hyperparams: /work/wt/fit/agents/hyperparams/ppo.yml
  section: coopfdi_task
  checkpoint_every: 200000
  progress_bar: true
  n_envs: null
  threads: 1
  run_name: coopfdi_task__ppo__s0__20261217-173550
algo: ppo
section: coopfdi_task
hyperparams:
  n_envs: 8
  frame_stack: 4
  policy: MlpPolicy
  n_steps: 1024
  batch_size: 1024
  n_epochs: 5
  learning_rate: 0.0001
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  use_sde: true
  sde_sample_freq: -1
  policy_kwargs:
    net_arch:
    - 256
    - 256
    activation_fn: tanh
  residual:
    base: scripted-huddle
    log_std:
    - -6.17
    - -6.17
    - -3.46
    critic_warmup: 61440
  env_kwargs: {}
n_envs: 8
