# tuned by: smc-tracker tune --controller kanayama --trajectory condition2 circle figure8 --duration 20 --dt 0.01 --seeds 4 --budget 1000 --seed 0 --validate docs/figures_tuning/val_lane_change.csv docs/figures_tuning/val_loop.csv --out docs/figures_tuning/kanayama
# gains for controller kanayama, tuned at the control period dt = 0.01 s (100 Hz): run smc_controller with that dt.
# only the tuned keys (and the controller they belong to); the rest keep their values.
# use: --ros-args --params-file tuned.yaml, or smc-tracker simulate --config tuned.yaml
smc_controller:
  ros__parameters:
    controller: 'kanayama'
    kx: 13.636563171825612
    ky: 27.999422256424747
    kth: 16.551985548757244
    kv: 93.81519569858031
    kw: 20.908704806990876
