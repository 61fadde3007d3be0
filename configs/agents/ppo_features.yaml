# PPO on line features (geometry features + the scenario's noise) at the camera rate,
# trained on `paper` and `fast` at once on PyBullet (base/features.yaml), with brief
# simulated detector faults.
extends: base/features.yaml
name: ppo_features
algo: ppo
n_timesteps: 100000
train_wrappers:  # training envs only: brief detector faults (wrong line, lost row)
  - FeatureGlitches: {p_start: 0.003, mean_steps: 15, px: 250.0, rad: 0.4, p_invalid: 0.3}
normalize: {norm_obs: false, norm_reward: true, clip_reward: 10.0}
hyperparams:
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
policy_kwargs:
  net_arch: {pi: [64, 64], vf: [64, 64]}
  activation_fn: tanh
  log_std_init: -1.0
eval:
  freq: 40000
checkpoint: {freq: 100000}
