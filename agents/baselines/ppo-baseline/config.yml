args:
  timesteps: 540000
  seed: 0
  out: /tmp/k/r4/ship0
  hyperparams: /work/main/agents/hyperparams/ppo.yml
  section: coopfdi_options
  checkpoint_every: 200000
  progress_bar: false
  n_envs: null
  threads: 1
  backend: batched
  workers: 1
  run_name: coopfdi_task__ppo__s0__20261224-184057
algo: ppo
section: coopfdi_options
hyperparams:
  n_envs: 8
  policy: MlpPolicy
  n_steps: 60
  batch_size: 360
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.96
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch:
    - 128
    - 128
    activation_fn: tanh
  options:
    decision_steps: 10
  env_kwargs:
    rewards:
      meeting: 1.0
      undiagnosed_per_step: -0.05
n_envs: 8
