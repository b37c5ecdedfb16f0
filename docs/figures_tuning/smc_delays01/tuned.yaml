# tuned by: smc-tracker tune --controller smc --trajectory condition2 circle figure8 --duration 20 --dt 0.01 --seeds 4 --delays 0 1 --budget 1000 --seed 0 --validate docs/figures_tuning/val_lane_change.csv docs/figures_tuning/val_loop.csv --quiet --out docs/figures_tuning/smc_delays01
# gains for controller smc, law proposed, tuned at the control period dt = 0.01 s (100 Hz): run smc_controller with that dt.
# only the tuned keys (and the controller they belong to); the rest keep their values.
# use: --ros-args --params-file tuned.yaml, or smc-tracker simulate --config tuned.yaml
smc_controller:
  ros__parameters:
    controller: 'smc'
    law: 'proposed'
    k1: 20.77695781553333
    k2: 4.212555955617926
    l1: 0.01781208840291023
    l2: 0.10663821620854683
    lambda1: 18.49088505380209
    lambda2: 17.923789294927268
    alpha: 0.8557992033559322
    beta: 0.5261684098009243
    gamma: 0.10677775477508568
    p: 0.9092327673314028
    lookahead_time: 0.4519799001037337
    lookahead_filter: 0.8004828019000262
