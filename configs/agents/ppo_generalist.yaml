# PPO on line features at the camera rate, trained to generalize: on the TRAIN fields
# of four scenarios (one env each), with `sparse`, `rough`, `weedy` and `wide_start`
# held out (never trained on, never used to select the checkpoint).
# What it adds to ppo_features.yaml (paper + fast):
# - more training scenarios: nominal (flat, regular, no lag) and curved (a sinusoidal row);
# - domain randomisation: the true camera drawn within +-20% on every training scenario
#   (nominal and curved have no miscalibration of their own), and on nominal a start
#   anywhere within 0.4 m and 0.15 rad of the row (recoveries from either side);
# - a sharper precise-tracking Gaussian in the reward (c_near 0.03 m, the env's default
#   0.1 m): at 1 cm off the row it costs 5% of the tracking reward instead of 0.5%, so
#   the steady phase pays for holding the row, not only for being near it;
# - brief detector faults (FeatureGlitches) on the training envs, as ppo_features.
# The checkpoint is selected on the validation seeds of the four training scenarios
# (their starts as the scenarios define them), by "best validation success, then return".
name: ppo_generalist
algo: ppo
policy: MlpPolicy
n_timesteps: 200000
n_envs: 4
vec_env: dummy
env_id: CropRow-v0
trained_on: [paper, nominal, curved, fast]
env_kwargs:
  feature_source: geometry
  dynamics: pybullet
  obs_type: features
  action_type: omega
  scenario_overrides: {miscalibrate: camera, miscalibration: 0.2}
  reward_weights: {c_near: 0.03}
env_variants:  # one per env of the VecEnv
  - {scenario: paper}
  - {scenario: nominal,
     scenario_overrides: {start: {y: 0.0, theta: 0.0, jitter_y: 0.4, jitter_theta: 0.15}}}
  - {scenario: curved}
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
  freq: 50000
  n_episodes: 3
  env_variants:  # the training scenarios as defined (validation fields)
    - {scenario: paper}
    - {scenario: nominal}
    - {scenario: curved}
    - {scenario: fast}
checkpoint: {freq: 25000}
