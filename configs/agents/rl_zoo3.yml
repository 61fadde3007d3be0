# rl-zoo3 hyperparameters for the learnable ids (crowrow_env/learnable.py):
# configs/agents/ppo_features.yaml's learning problem, one scenario per job:
#   python -m rl_zoo3.train --algo ppo --env CropRowLearn-v1 --gym-packages crowrow_env \
#     --conf-file configs/agents/rl_zoo3.yml
# (CropRowLearn-Fast-v1 for `fast`). The ids carry the env keywords and the wrapper stack
# of configs/agents/base/features.yaml, so this file gives only what ppo_features.yaml
# adds: the training-time detector faults (FeatureGlitches, on the raw env under the
# stack, through the id's train_wrappers keyword), VecNormalize, every PPO
# hyperparameter, the policy and 100,000 steps. rl-zoo3 builds its evaluation env from
# the command line's env keywords (none), so its evaluations meet no faults, as
# crowrow train's validations. Passing --env-kwargs replaces env_kwargs below (faults
# included): add train_wrappers to it then.
# Its differences from ppo_features.yaml, which rl-zoo3 cannot express:
# - one scenario for every env of a job: ppo_features.yaml alternates `paper` and `fast`
#   over its 4 envs (run a second job on CropRowLearn-Fast-v1 to cover `fast`);
# - its resets are seedless: training and evaluation resets both land in the scenario's
#   train block (split "train"), with no separate validation fields
#   (--eval-env-kwargs split:"'validation'" moves the evaluations to the validation
#   block), and its best model is chosen by evaluation return alone.
CropRowLearn-v1: &ppo_features
  policy: MlpPolicy
  n_envs: 4
  n_timesteps: 100000
  env_kwargs:
    train_wrappers:
      - FeatureGlitches: {p_start: 0.003, mean_steps: 15, px: 250.0, rad: 0.4, p_invalid: 0.3}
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
CropRowLearn-Fast-v1: *ppo_features
