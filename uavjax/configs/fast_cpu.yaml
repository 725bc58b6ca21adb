# Beyond the paper: a recipe that aims at a good urban policy (sensors) within about two
# minutes on a 2-core CPU, compile included (issue 28). The paper's defaults stay what
# `reproduce` uses; this is a named alternative.
# Use it with: python -m uavjax.train --config configs/fast_cpu.yaml
# What each line buys is measured by benchmarks/ablate_fast.py (benchmarks/README.md,
# "Time to a good policy"); the time to SR 0.8 / 0.9 / 0.95 by benchmarks/bench_learn.py.
train:
  updates_per_iter: 16        # one update per 4 env steps (as train.yaml): fewer env steps
                              # to the same SR than 8, and updates of these nets are cheap
  total_episodes: 100000      # stop on the env-step budget instead: early episodes crash
  max_env_steps: 192000       # within seconds, so an episode count ends too soon; the
                              # policy still improves over the last 32k steps of it
  # Which policy is handed over. Validating changes nothing in the training itself
  # (the same seed flies the same policies), only which of them is evaluated.
  select_from: 128000         # no validation before 128k env steps: earlier policies are
                              # rarely the best, and each validation is one more lucky
                              # draw for the selection (and seconds of the two minutes)
  select_every: 5             # then every 5 chunks (16k env steps) and at the end
  select_trials: 200          # 200 validation trials, not 100: a pick less flattered by
                              # one validation's luck (evaluation: 100, as ever)
  select_target: false        # the online actor only: the target actor (τ 0.02) flies
                              # nearly the same policy, a second draw per validation
  checkpoint_every: 1000      # no checkpoint along the way (the last is still written):
                              # a two-minute run is run again rather than resumed
agent:
  actor_hidden: [128, 128]    # about 9× fewer FLOPs per update than the paper's
  critic_hidden: [128, 128]
  actor_lr: 3.0e-4            # tuned.yaml's 1e-4 left one seed in three far behind
  critic_lr: 1.0e-3           # as configs/tuned.yaml: the critic leads
  n_step: 3                   # 3-step TD targets, as FastTD3 (ablate_fast: n_step_1)
  batch_size: 128             # half the paper's 256: cheaper updates, as good per env step here
env:
  obs_target_height: true     # as configs/tuned.yaml
  rewards:
    kind: progress
    progress_gamma: 1.0
