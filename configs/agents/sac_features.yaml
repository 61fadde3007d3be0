# SAC on line features (geometry features + the scenario's noise), one decision (and one
# gradient step per VecEnv step) per camera frame, trained on `paper` and `fast` at once,
# on PyBullet.
name: sac_features
algo: sac
policy: MlpPolicy
n_timesteps: 200000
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
wrappers:
  - ActionRepeat: {repeat: 3}
  - UnitAction: {low: -1.0, high: 1.0}
  - ScaledFeatures: {width: 640, height: 480}
  - TargetSpeed: {scale: 3.0}
  - PreviousAction
  - FrameStackObservation: {stack_size: 3}
  - FlattenObservation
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
seeds: {train: [0, 99000], validation: [99000, 99010]}
eval:
  freq: 20000
  n_episodes: 3
checkpoint: {freq: 50000}
