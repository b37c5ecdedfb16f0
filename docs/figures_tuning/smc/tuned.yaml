# tuned by: smc-tracker tune --controller smc --trajectory condition2 circle figure8 --duration 20 --dt 0.01 --seeds 4 --budget 1000 --seed 0 --validate docs/figures_tuning/val_lane_change.csv docs/figures_tuning/val_loop.csv --out docs/figures_tuning/smc
# gains for controller smc, law proposed, tuned at the control period dt = 0.01 s (100 Hz): run smc_controller with that dt.
# only the tuned keys (and the controller they belong to); the rest keep their values.
# use: --ros-args --params-file tuned.yaml, or smc-tracker simulate --config tuned.yaml
smc_controller:
  ros__parameters:
    controller: 'smc'
    law: 'proposed'
    k1: 33.37879505693182
    k2: 7.456601358554339
    l1: 0.17602288296417232
    l2: 0.20289508815740032
    lambda1: 19.99134119252598
    lambda2: 18.15336623429786
    alpha: 0.8624554722238449
    beta: 0.17466848044493877
    gamma: 0.16372425654957212
    p: 0.08547379145267425
    lookahead_time: 0.8971289630074042
    lookahead_filter: 0.09464579842548279
