# Issue 21, item 5: what moving obstacles mean for learning. TD3 (sensors) on the
# urban_traffic preset (urban + 48 moving boxes along the streets at flight levels 5-60 m),
# trained and evaluated with every box at one speed: 0 (the boxes stand still where the
# moving ones start), 2, 5 and 10 m/s. The traffic's routes, sizes and phases are the same
# in every arm (scene.traffic.speed [s, s] draws each box's speed as s; the other draws do
# not change), so the arms differ in the speed alone. Budget: configs/fast_cpu.yaml
# (192 k env steps). Each arm against 0 m/s, paired by seed (5 seeds: a claim is made).
#   python benchmarks/learn_grid.py benchmarks/grids/traffic_speed.yaml --jobs 8
name: traffic_speed
title: "TD3 on urban_traffic: SR against the traffic's speed (issue 21)"
description: >-
  TD3, sensors, configs/fast_cpu.yaml budget (192 k env steps, 64 envs), on the
  urban_traffic preset with every one of its 48 moving boxes at the speed of the arm
  (env.scene.traffic.speed=[s, s]); trained and evaluated at that speed.
seeds: 5
reference: speed_0
train: [--config, configs/fast_cpu.yaml, --scene, urban_traffic, --algo, td3]
arms:
  - name: speed_0
    label: "0 m/s (standing boxes)"
    train: ["env.scene.traffic.speed=[0.0, 0.0]"]
  - name: speed_2
    label: "2 m/s"
    train: ["env.scene.traffic.speed=[2.0, 2.0]"]
  - name: speed_5
    label: "5 m/s"
    train: ["env.scene.traffic.speed=[5.0, 5.0]"]
  - name: speed_10
    label: "10 m/s"
    train: ["env.scene.traffic.speed=[10.0, 10.0]"]
