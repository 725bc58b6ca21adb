# Issue 22, results: several UAVs per world flown by one shared policy. M = 4 and 8, in
# the swap task (M UAVs on a 100 m circle, each to its antipode, in the open preset: the
# UAVs are each other's only obstacles) and in urban (random starts near the centre and
# random targets), TD3 and TD3-H. TD3-H's avoidance flag comes from the expert rule
# (--avoidance expert), not from a trained classifier: a classifier needs a collection,
# labels and a training per seed and setting (the paper's pipeline, uavjax.reproduce),
# which does not fit a grid of minutes-long runs; the expert is the labeller that
# pipeline trains its classifier on. Every arm steps 64 UAVs at once (16 worlds of 4, 8
# of 8) so that the update-to-data ratio and the budget in UAV steps are those of
# configs/fast_cpu.yaml (192 k). SR is per UAV (each UAV's episode a trial); the UAV-UAV
# collision rate is the share of UAV trials ended by another UAV. TD3-H against TD3 in
# each setting, paired by seed (5 seeds).
#   python benchmarks/learn_grid.py benchmarks/grids/multi_uav.yaml --jobs 8
name: multi_uav
title: "Several UAVs per world: per-UAV SR and UAV-UAV collisions (issue 22)"
description: >-
  One shared policy (parameter sharing) flies every UAV; configs/fast_cpu.yaml budget
  (192 k UAV steps, 64 UAVs stepped together). swap: the open preset, M UAVs on a 100 m
  circle each to its antipode; urban: the urban preset, random starts within 20 m of the
  centre. TD3-H: the avoidance flag from the expert rule (--avoidance expert).
seeds: 5
comparisons:
  - [swap_m4_td3h, swap_m4_td3]
  - [swap_m8_td3h, swap_m8_td3]
  - [urban_m4_td3h, urban_m4_td3]
  - [urban_m8_td3h, urban_m8_td3]
train: [--config, configs/fast_cpu.yaml, --algo, td3]
arms:
  - name: swap_m4_td3
    label: "swap (open), M = 4, TD3"
    train: [--scene, open, --task, swap, --uavs, "4", --num-envs, "16"]
  - name: swap_m4_td3h
    label: "swap (open), M = 4, TD3-H (expert)"
    train: [--scene, open, --task, swap, --uavs, "4", --num-envs, "16", --avoidance, expert]
  - name: swap_m8_td3
    label: "swap (open), M = 8, TD3"
    train: [--scene, open, --task, swap, --uavs, "8", --num-envs, "8"]
  - name: swap_m8_td3h
    label: "swap (open), M = 8, TD3-H (expert)"
    train: [--scene, open, --task, swap, --uavs, "8", --num-envs, "8", --avoidance, expert]
  - name: urban_m4_td3
    label: "urban, M = 4, TD3"
    train: [--scene, urban, --uavs, "4", --num-envs, "16"]
  - name: urban_m4_td3h
    label: "urban, M = 4, TD3-H (expert)"
    train: [--scene, urban, --uavs, "4", --num-envs, "16", --avoidance, expert]
  - name: urban_m8_td3
    label: "urban, M = 8, TD3"
    train: [--scene, urban, --uavs, "8", --num-envs, "8"]
  - name: urban_m8_td3h
    label: "urban, M = 8, TD3-H (expert)"
    train: [--scene, urban, --uavs, "8", --num-envs, "8", --avoidance, expert]
