# rl-zoo3 hyperparameters for CropRow-v0, the same learning problem as
# configs/agents/ppo_features.yaml (rl-zoo3's format: env_wrapper as dotted class paths).
#   python -m rl_zoo3.train --algo ppo --env CropRow-v0 --gym-packages crowrow_env \
#     --conf-file configs/agents/rl_zoo3.yml \
#     --env-kwargs scenario:"'paper'" split:"'train'" -n 300000
CropRow-v0:
  policy: MlpPolicy
  n_envs: 4
  n_timesteps: 300000
  env_wrapper:
    - crowrow_env.wrappers.ActionRepeat: {repeat: 3}
    - crowrow_env.wrappers.UnitAction: {low: -1.0, high: 1.0}
    - crowrow_env.wrappers.ScaledFeatures: {width: 640, height: 480}
    - crowrow_env.wrappers.TargetSpeed: {scale: 3.0}
    - crowrow_env.wrappers.PreviousAction
    - gymnasium.wrappers.FrameStackObservation: {stack_size: 3}
    - gymnasium.wrappers.FlattenObservation
  normalize: {norm_obs: false, norm_reward: true, clip_reward: 10.0}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: {pi: [64, 64], vf: [64, 64]}, log_std_init: -1.0}
