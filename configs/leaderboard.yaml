# crowrow leaderboard: its tracks, their scenarios and the policies ranked on them.
# Validated by crowrow_env.study.leaderboard.load_config (unknown keys, scenarios or
# policy specs are errors that name the key). See docs/leaderboard.md.

# fields per (policy run, scenario): the first N seeds of each scenario's test block
# (1,000,500 on; nothing else reads it)
seeds: 10
# every track: the TRUE camera is drawn per episode within the scenario's
# `miscalibration` while every policy believes the nominal camera (`belief`: the
# paper's setup). paper, fast and wide_start have miscalibration 0.2 (±20%); nominal,
# curved, sparse, rough and weedy have 0: their true camera is the nominal one.
miscalibrate: camera
# a learned entry (agents:Name) is a run set: every run is evaluated on every field, and
# its figures aggregate over runs x fields. agents:PPOFeatures (5 runs, paper and fast)
# is not listed, to keep the run's time; rank it with --add agents:PPOFeatures.

tracks:
  features:
    description: "geometry features (the true row projected by the true camera, plus the scenario's noise), PyBullet"
    env: {obs_type: features, feature_source: geometry, dynamics: pybullet}
    scenarios: [paper, nominal, curved, sparse, rough, weedy, fast, wide_start]
    policies: [baselines:IBVS, baselines:RIBVS, baselines:UVC, baselines:SpeedAwareRIBVS,
               agents:PPOGeneralist, agents:SACFeatures, agents:TQCFeatures]
    reference: baselines:RIBVS
  paper:
    description: "Table I's setup: features from the project's perception on 640x480 images, PyBullet, scenario paper"
    env: {obs_type: features, feature_source: perception, dynamics: pybullet, image_size: [640, 480]}
    scenarios: [paper]
    policies: [baselines:IBVS, baselines:RIBVS, baselines:UVC, baselines:SpeedAwareRIBVS,
               agents:PPOGeneralist]
    reference: baselines:RIBVS
  pixels:
    description: "160x120 rgb observations, PyBullet; the policy sees only the image (and, if analytic, the nominal camera)"
    env: {obs_type: rgb, feature_source: geometry, dynamics: pybullet, image_size: [160, 120]}
    scenarios: [nominal, paper]
    policies: ["agents.pipeline:PerceptionRIBVS", "agents:PPOPixels"]
    reference: "agents.pipeline:PerceptionRIBVS"
  field:
    description: "whole fields (6 rows, headland turns, row entries) with interventions, geometry features plus odometry, PyBullet"
    env: {task: field, obs_type: field_features, feature_source: geometry, dynamics: pybullet}
    # the whole-field metric set (crowrow_env/study/metric_sets.py, docs/field.md): ranked
    # on rows completed, then interventions, then RMSE x_v in the rows; one episode is
    # one field driven with interventions
    metrics: field
    scenarios: [field, field_gaps]
    policies: [baselines:RowSwitcher]
    reference: baselines:RowSwitcher

# --quick: a smoke test of every track (2 seeds, short episodes, 2 features scenarios,
# a short field)
quick:
  seeds: 2
  duration: 3.0
  scenarios:
    features: [paper, nominal]
    paper: [paper]
    pixels: [nominal]
    field: [field, field_gaps]
  # a field track's quick episode: 2 rows of 8 m and one switch, in 25 s
  overrides:
    field: {duration: 25.0, field: {row_length: 8.0}, coverage: {rows: 2}}
