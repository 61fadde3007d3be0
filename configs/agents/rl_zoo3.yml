# rl-zoo3 hyperparameters for CropRow-v0: configs/agents/ppo_features.yaml's learning
# problem, as far as rl-zoo3's format can say it (env_wrapper: dotted class paths,
# innermost first; env keywords on the command line):
#   python -m rl_zoo3.train --algo ppo --env CropRow-v0 --gym-packages crowrow_env \
#     --conf-file configs/agents/rl_zoo3.yml \
#     --env-kwargs scenario:"'paper'" split:"'train'" feature_source:"'geometry'" \
#       dynamics:"'pybullet'" scenario_overrides:"{'miscalibrate': 'camera'}"
# The same as ppo_features.yaml: the env keywords above, the wrapper stack (with the
# training-time detector faults, FeatureGlitches, directly on the raw env), VecNormalize,
# every PPO hyperparameter and the policy, 100,000 steps.
# Its differences, which rl-zoo3 cannot express:
# - one scenario for every env (`paper` above): ppo_features.yaml alternates `paper`
#   and `fast` over its 4 envs (run a second rl-zoo3 job with scenario:"'fast'" to
#   cover `fast`);
# - rl-zoo3 wraps its evaluation env with the same env_wrapper, so its evaluations meet
#   the FeatureGlitches too (crowrow train's validations do not);
# - rl-zoo3's resets are seedless: each lands in the scenario's train range, with no
#   separate validation seeds, and its best model is chosen by evaluation return alone.
CropRow-v0:
  policy: MlpPolicy
  n_envs: 4
  n_timesteps: 100000
  env_wrapper:
    - crowrow_env.wrappers.FeatureGlitches: {p_start: 0.003, mean_steps: 15, px: 250.0, rad: 0.4, p_invalid: 0.3}
    - crowrow_env.wrappers.ActionRepeat: {repeat: 3}
    - crowrow_env.wrappers.UnitAction: {low: -1.0, high: 1.0}
    - crowrow_env.wrappers.ScaledFeatures: {width: 640, height: 480}
    - crowrow_env.wrappers.TargetSpeed: {scale: 3.0}
    - crowrow_env.wrappers.PreviousAction
    - gymnasium.wrappers.FrameStackObservation: {stack_size: 3}
    - gymnasium.wrappers.FlattenObservation
  normalize: "{'norm_obs': False, 'norm_reward': True, 'clip_reward': 10.0}"
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init=-1.0)"
