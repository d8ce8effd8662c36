args:
  timesteps: 399360
  seed: 0
  out: /tmp/s2/final
  hyperparams: /work/main/agents/hyperparams/ppo.yml
  section: coopfdi_task
  checkpoint_every: 200000
  progress_bar: true
  n_envs: null
  threads: 1
  run_name: coopfdi_task__ppo__s0__20261213-142258
algo: ppo
section: coopfdi_task
hyperparams:
  n_envs: 8
  frame_stack: 4
  policy: MlpPolicy
  n_steps: 256
  batch_size: 1024
  n_epochs: 5
  learning_rate: 3.0e-05
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch:
    - 256
    - 256
    log_std_init: -1.6
    activation_fn: tanh
  warm_start:
    episodes: 300
    epochs: 60
    batch_size: 1024
    learning_rate: 0.001
    probe_weight: 10.0
    dagger_rounds: 0
    dagger_episodes: 100
    bc_coef: 1.0
  env_kwargs: {}
n_envs: 8
