# What the line-feature agents (ppo_features, sac_features) share: trained on `paper` and
# `fast` at once on PyBullet (the variants are cycled over the envs of the VecEnv), on
# geometry features with the true camera off by up to 20%, one decision per camera frame
# through the same observation and action wrappers. Not a run by itself: a config says
# `extends: base/features.yaml` and adds its algorithm.
policy: MlpPolicy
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
seeds: {train: [0, 99000], validation: [99000, 99010]}
eval:
  n_episodes: 3
