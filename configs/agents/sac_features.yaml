# SAC on line features (geometry features + the scenario's noise) at the camera rate,
# trained on `paper` and `fast` (one env each, base/features.yaml) with brief detector
# faults: ppo_features.yaml's problem.
# Hyperparameters from rl-zoo's SAC settings for the PyBullet tasks: gSDE with
# log_std_init -3, 8 gradient steps every 8 VecEnv steps, tau 0.02, lr 7.3e-4, the
# entropy coefficient learned (ent_coef auto), 2,000 steps before learning, 2 envs;
# gamma stays 0.99 per decision (the reward's scale is built for it, rewards.py).
# (The shipped sac_features.zip was trained with an earlier config, in its .json.)
extends: base/features.yaml
name: sac_features
algo: sac
n_timesteps: 50000  # per run; 5 runs (crowrow train ... --runs 5) fit this machine's budget
n_envs: 2
trained_on: [paper, fast]
train_wrappers:  # training envs only: brief detector faults (wrong line, lost row)
  - FeatureGlitches: {p_start: 0.003, mean_steps: 15, px: 250.0, rad: 0.4, p_invalid: 0.3}
hyperparams:
  learning_rate: 0.00073
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 256
  tau: 0.02
  gamma: 0.99
  train_freq: 8
  gradient_steps: 8
  ent_coef: auto
  use_sde: true
policy_kwargs:
  net_arch: [256, 256]
  log_std_init: -3.0
eval:
  freq: 10000
checkpoint: {freq: 10000}
