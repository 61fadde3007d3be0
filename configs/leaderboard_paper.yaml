# The leaderboard's paper track alone (Table I's setup: perception on 640x480 images,
# PyBullet, scenario `paper` with its ±20% miscalibration, on the first 10 fields of the
# test block): the analytic laws and the shipped feature agents, every run of each.
# `crowrow leaderboard --config configs/leaderboard_paper.yaml` (docs/leaderboard.md).
seeds: 10
miscalibrate: camera

tracks:
  paper:
    description: "Table I's setup: features from the project's perception on 640x480 images, PyBullet, scenario paper"
    env: {obs_type: features, feature_source: perception, dynamics: pybullet, image_size: [640, 480]}
    scenarios: [paper]
    policies: [baselines:IBVS, baselines:RIBVS, baselines:UVC, baselines:SpeedAwareRIBVS,
               agents:PPOFeatures, agents:PPOGeneralist, agents:SACFeatures]
    reference: baselines:RIBVS

quick:
  seeds: 2
  duration: 3.0
  scenarios:
    paper: [paper]
