# Issue 24: does the avoidance state help? A TEMPLATE for benchmarks/hitl_grid.py (not
# for learn_grid.py directly): {scene}, {algo}, {config}, {classifier} (trained on
# expert labels of groups flown by the plain arm's seed-0 policy, reading the bearing
# range) and {classifier_nobearing} (the same groups without it) are filled in per scene
# and algorithm, and the filled grid is written beside the runs.
# Arms: the plain model; the plain model with the bearing reading in its observation
# (the control: the classifier's extra input given to the baseline); the expert flag
# (the upper bound of a perfect classifier) with the paper's avoidance design and with
# the alternative one; the classifier flag with the paper's design, without the bearing
# reading, and with each alternative (smaller μ; r_sec as progress; the clear-path leave
# rule; part of the yaw penalty kept; progress + clear path + a 40-step cap).
#   python benchmarks/hitl_grid.py --scene urban --algo td3 --jobs 12
name: "hitl_{scene}_{algo}"
title: "Does the avoidance state help? {algo} on {scene} (issue 24)"
description: >-
  {algo} on {scene} with {config}; each -H arm against the plain arm and against the
  plain arm with the bearing reading, paired by seed. Classifier: expert labels (rule
  any) of groups flown by the plain arm's seed-0 policy.
seeds: 5
reference: plain
comparisons:
  - [plain_bearing, plain]
  - [expert, plain_bearing]
  - [expert_alt, plain_bearing]
  - [clf, plain_bearing]
  - [clf_nobearing, plain]
  - [clf_small_mu, plain_bearing]
  - [clf_progress, plain_bearing]
  - [clf_clear, plain_bearing]
  - [clf_yaw, plain_bearing]
  - [clf_alt, plain_bearing]
  - [clf_alt, clf]
train: [--config, "{config}", --scene, "{scene}", --algo, "{algo}"]
arms:
  - name: plain
    label: "{algo}"
    train: []
  - name: plain_bearing
    label: "{algo} + bearing reading in the observation"
    train: [env.obs_bearing_reading=true]
  - name: expert
    label: "{algo}-H, expert flag, paper design"
    train: [--avoidance, expert]
  - name: expert_alt
    label: "{algo}-H, expert flag, progress + clear path + cap 40"
    train: [--avoidance, expert, env.rewards.sec_kind=progress,
            env.avoidance.leave=clear_path, env.avoidance.max_steps=40]
  - name: clf
    label: "{algo}-H, classifier (bearing), paper design"
    train: [--avoidance, "classifier:{classifier}"]
  - name: clf_nobearing
    label: "{algo}-H, classifier (no bearing), paper design"
    train: [--avoidance, "classifier:{classifier_nobearing}"]
  - name: clf_small_mu
    label: "{algo}-H, classifier, μ₂ = 0.03, μ₁ = 0.01"
    train: [--avoidance, "classifier:{classifier}", env.rewards.sec_mu2=0.03,
            env.rewards.sec_mu1=0.01]
  - name: clf_progress
    label: "{algo}-H, classifier, r_sec as progress"
    train: [--avoidance, "classifier:{classifier}", env.rewards.sec_kind=progress]
  - name: clf_clear
    label: "{algo}-H, classifier, clear-path leave rule"
    train: [--avoidance, "classifier:{classifier}", env.avoidance.leave=clear_path]
  - name: clf_yaw
    label: "{algo}-H, classifier, half the yaw penalty kept"
    train: [--avoidance, "classifier:{classifier}", env.rewards.sec_yaw_factor=0.5]
  - name: clf_alt
    label: "{algo}-H, classifier, progress + clear path + cap 40"
    train: [--avoidance, "classifier:{classifier}", env.rewards.sec_kind=progress,
            env.avoidance.leave=clear_path, env.avoidance.max_steps=40]
