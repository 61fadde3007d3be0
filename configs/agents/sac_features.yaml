# SAC on line features (geometry features + the scenario's noise), one decision (and one
# gradient step per VecEnv step) per camera frame, trained on `paper` and `fast` at once,
# on PyBullet (base/features.yaml).
extends: base/features.yaml
name: sac_features
algo: sac
n_timesteps: 200000
hyperparams:
  learning_rate: 0.0003
  buffer_size: 200000
  learning_starts: 5000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
policy_kwargs:
  net_arch: [64, 64]
eval:
  freq: 20000
checkpoint: {freq: 50000}
