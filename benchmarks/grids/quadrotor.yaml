# Issue 23, learning: TD3 on the quadrotor in urban (sensors), with the paper's velocity
# increments and with collective thrust + body rates (CTBR), beside the point mass; and
# the velocity-increment quadrotor trained with domain randomisation (mass x0.8-1.2, drag
# x0.5-1.5, motor time constant 10-40 ms, range noise std 0-0.5 m, control latency 0-1
# steps, drawn per episode), evaluated on the nominal model (--randomize off) and on the
# randomised one (--randomize on), as is the quadrotor trained without it. Budget:
# configs/fast_cpu.yaml (192 k env steps) for every arm. 5 seeds: each quadrotor arm
# against the point mass, and randomised training against nominal training on each
# model, paired by seed.
#   python benchmarks/learn_grid.py benchmarks/grids/quadrotor.yaml --jobs 8
name: quadrotor
title: "The quadrotor in urban: velocity increments and CTBR beside the point mass, and domain randomisation (issue 23)"
description: >-
  TD3, sensors, urban, configs/fast_cpu.yaml budget (192 k env steps, 64 envs). The
  randomisation ranges are set in every arm (env.randomize.*) and used where
  env.randomize.enabled is true: in quad_vi_rand's training and in the --randomize on
  evaluations.
seeds: 5
reference: point_mass
comparisons:
  - [quad_vi_rand/randomized, quad_vi/randomized]
  - [quad_vi_rand/nominal, quad_vi/nominal]
train: [--config, configs/fast_cpu.yaml, --scene, urban, --algo, td3,
        "env.randomize.mass_scale=[0.8, 1.2]", "env.randomize.drag_scale=[0.5, 1.5]",
        "env.randomize.motor_tau=[0.01, 0.04]", "env.randomize.range_noise_std=[0.0, 0.5]",
        "env.randomize.latency_steps=[0, 1]"]
arms:
  - name: point_mass
    label: "point mass, velocity increments"
    train: [--dynamics, point_mass, --action, velocity_increment]
  - name: quad_vi
    label: "quadrotor, velocity increments"
    train: [--dynamics, quadrotor, --action, velocity_increment]
    evaluations:
      nominal: [--randomize, "off"]
      randomized: [--randomize, "on"]
  - name: quad_ctbr
    label: "quadrotor, CTBR"
    train: [--dynamics, quadrotor, --action, ctbr]
  - name: quad_vi_rand
    label: "quadrotor, velocity increments, randomised training"
    train: [--dynamics, quadrotor, --action, velocity_increment, env.randomize.enabled=true]
    evaluations:
      nominal: [--randomize, "off"]
      randomized: [--randomize, "on"]
