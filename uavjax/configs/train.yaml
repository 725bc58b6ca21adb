# The training loop (uavjax.training.TrainConfig). Agent hyper-parameters live in
# configs/td3.yaml and configs/ddpg.yaml; the environment in configs/env.yaml + preset.
num_envs: 64              # envs stepped together (--num-envs)
total_episodes: 1500      # finished episodes across all envs (the paper's budget)
seed: 0
updates_per_iter: 16      # gradient updates per iteration of N env steps (U); 16 at 64 envs
                          # is one update per 4 env steps (benchmarks/README.md, "Learning")
warmup_steps: 5000        # transitions of uniform random actions before learning
buffer_capacity: 200000   # replay buffer rows (kept on the device, checkpointed)
chunk_iters: 50           # iterations per jitted chunk (one log line per chunk)
checkpoint_every: 10      # chunks between checkpoints
ma_alpha: 0.05            # ma-reward ← (1 − α)·ma + α·episode return (paper fig. 7)
eval_trials: 100          # evaluation trials after training (SPEC §10)
eval_seed: 12345          # fixed evaluation seed
select_every: 10          # validate the policy (eval_trials trials, select_seed) every this
                          # many chunks and at the end; the best one is evaluated and kept
                          # in best_policy.msgpack (0: evaluate the last policy)
select_seed: 54321        # seed of the validation targets (≠ eval_seed)
select_from: 0            # validate only from this many env steps on (0: from the
                          # start); the last policy is validated in any case
select_trials: 0          # trials of each validation (0: eval_trials), a multiple k of
                          # eval_trials: k sets, seeds select_seed … select_seed + k − 1;
                          # more trials pick a policy less flattered by one draw's luck
select_target: true       # at each validation, the target (Polyak-averaged) actor flies the
                          # same trials as a candidate of its own
max_env_steps: 0          # also stop after this many env steps (0: no limit)
devices: all              # shard the envs, replay buffer and batch over all devices, or a count
