# PPO on line features (geometry features + the scenario's noise) at the camera rate,
# trained on `paper` and `fast` at once on PyBullet (the variants
# are cycled over the envs of the VecEnv), with brief simulated detector faults.
name: ppo_features
algo: ppo
policy: MlpPolicy
n_timesteps: 100000
n_envs: 4
vec_env: dummy
env_id: CropRow-v0
env_kwargs:
  feature_source: geometry
  dynamics: pybullet
  obs_type: features
  action_type: omega
  scenario_overrides: {miscalibrate: camera}  # the true camera off by up to 20%
env_variants:  # cycled over the n_envs
  - {scenario: paper}
  - {scenario: fast}
train_wrappers:  # training envs only: brief detector faults (wrong line, lost row)
  - FeatureGlitches: {p_start: 0.003, mean_steps: 15, px: 250.0, rad: 0.4, p_invalid: 0.3}
wrappers:
  - ActionRepeat: {repeat: 3}
  - UnitAction: {low: -1.0, high: 1.0}
  - ScaledFeatures: {width: 640, height: 480}
  - TargetSpeed: {scale: 3.0}
  - PreviousAction
  - FrameStackObservation: {stack_size: 3}
  - FlattenObservation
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
seeds: {train: [0, 99000], validation: [99000, 99010]}
eval:
  freq: 40000
  n_episodes: 3
checkpoint: {freq: 100000}
