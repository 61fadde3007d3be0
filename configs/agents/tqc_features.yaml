# TQC (sb3-contrib: SAC with truncated quantile critics) on line features at the camera
# rate, trained on `paper` and `fast` (one env each, base/features.yaml) with brief
# detector faults: ppo_features.yaml's problem, with sac_features.yaml's rl-zoo PyBullet
# settings (gSDE, log_std_init -3, train_freq/gradient_steps 8, tau 0.02, lr 7.3e-4,
# ent_coef auto, learning_starts 2000, 2 envs), 2 critics of 25 quantiles, the top 2 of
# each dropped.
extends: sac_features.yaml
name: tqc_features
algo: tqc
hyperparams:
  top_quantiles_to_drop_per_net: 2
policy_kwargs:
  n_critics: 2
  n_quantiles: 25
