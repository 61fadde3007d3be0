# PPO with a CNN (SB3's NatureCNN) on rgb images: the env renders 160x120 (the pixels
# track's size), the agent sees it resized to 80x60, one decision per camera frame.
# Trained on PyBullet on the TRAIN fields of both pixels-track scenarios, two envs each:
# `nominal` with wider starts than the scenario's (recoveries from either side), and
# `paper` as defined (+-20% true camera, lag, noise, rough ground, sparse plants, the
# start outside the row); half the training episodes are mirrored (MirrorEpisodes).
# The checkpoint is selected on the validation seeds of both scenarios, by "best
# validation success, then return". The shipped run set (agents/checkpoints/ppo_pixels/)
# was trained by `crowrow train ppo_pixels --runs 3 --seed 0 --n-timesteps 120000` (the
# validation and checkpoint frequencies scale with it: every 12,000 and 30,000 steps).
name: ppo_pixels
algo: ppo
policy: CnnPolicy
n_timesteps: 200000
n_envs: 4
vec_env: subproc
env_id: CropRow-v0
trained_on: [nominal, paper]
env_kwargs:
  feature_source: geometry
  dynamics: pybullet
  obs_type: rgb
  image_size: [160, 120]
  action_type: omega
  scenario_overrides: {miscalibrate: camera}
env_variants:  # one per env of the VecEnv
  - {scenario: nominal,
     scenario_overrides: {start: {y: 0.0, theta: 0.0, jitter_y: 0.4, jitter_theta: 0.15}}}
  - {scenario: paper}
  - {scenario: nominal,
     scenario_overrides: {start: {y: 0.0, theta: 0.0, jitter_y: 0.4, jitter_theta: 0.15}}}
  - {scenario: paper}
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
  n_episodes: 3
  env_variants:  # both training scenarios as defined (validation fields)
    - {scenario: nominal}
    - {scenario: paper}
checkpoint: {freq: 50000}
