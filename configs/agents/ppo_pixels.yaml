# PPO with a CNN (SB3's NatureCNN) on rgb images: the env renders 160x120 (the pixels
# track's size), the agent sees it resized to 80x60, one decision per camera frame.
# Trained on `nominal` on PyBullet, with wider starts than the scenario's so that it
# also meets recoveries; half the training episodes are mirrored (MirrorEpisodes).
name: ppo_pixels
algo: ppo
policy: CnnPolicy
n_timesteps: 200000
n_envs: 4
vec_env: subproc
env_id: CropRow-v0
env_kwargs:
  feature_source: geometry
  dynamics: pybullet
  obs_type: rgb
  image_size: [160, 120]
  action_type: omega
  scenario: nominal
  scenario_overrides:
    miscalibrate: camera
    start: {y: 0.0, theta: 0.0, jitter_y: 0.4, jitter_theta: 0.15}
train_wrappers:  # training envs only: every other episode seen in the mirror
  - MirrorEpisodes: {p: 0.5}
wrappers:
  - ActionRepeat: {repeat: 3}
  - UnitAction: {low: -1.0, high: 1.0}
  - ResizeObservation: {shape: [60, 80]}
normalize: {norm_obs: false, norm_reward: true, clip_reward: 10.0}
hyperparams:
  n_steps: 256
  batch_size: 128
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
policy_kwargs:
  log_std_init: -1.0
  features_extractor_kwargs: {features_dim: 128}  # NatureCNN's last layer (default 512)
seeds: {train: [0, 99000], validation: [99000, 99010]}
eval:
  freq: 20000
  n_episodes: 6
checkpoint: {freq: 50000}
