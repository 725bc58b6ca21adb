#!/usr/bin/env bash
# Human in the loop (issue 6) on one GPU: TD3-H and DDPG-H against TD3 and DDPG, urban,
# the same config and budget (1500 episodes), 3 seeds each; the expert rule stands in for
# the person (SPEC §9; paper fig. 5: baseline → collect → label → classifier → -H).
#
# Usage: bash benchmarks/hitl_suite.sh base|hitl|table|all OUT_DIR [SECONDS]
#   base:  the 6 baselines side by side; then, per algorithm, collect 2000 groups from its
#          seed-0 baseline, label them by the expert rule, train the classifier
#   hitl:  the 6 -H runs side by side, each with its algorithm's classifier
#   table: SR and weighted ASS (mean ± sd over seeds) and the classifiers' held-out scores
#   all:   base, hitl, table (≈ 2 × one training run; more than one 10-minute call)
# Runs live in runs/hitl (kept between calls on a warm machine); OUT_DIR gets hitl.tgz
# (logs, eval.json, config.yaml, the classifiers; no checkpoints, no groups) and
# table.md. On a fresh machine, `hitl` needs only the classifiers: unpack hitl.tgz into
# runs/hitl here and carry runs/hitl.
# Settings (environment): CONFIG (configs/tuned.yaml; "" = the paper's defaults), OBS
# (sensors), NGROUPS (2000), RULE (any), SEEDS ("0 1 2"), ALGOS ("td3 ddpg"), EPISODES
# (the config's: 1500), RUNS (runs/hitl), EXTRA (more train flags / overrides, e.g. for a
# CPU smoke test: EXTRA="--num-envs 8 env.max_steps=60" EPISODES=8 SEEDS=0 NGROUPS=60).
set -u
mode=${1:?usage: hitl_suite.sh base|hitl|table|all OUT_DIR [SECONDS]}
out=${2:?usage: hitl_suite.sh base|hitl|table|all OUT_DIR [SECONDS]}
limit=${3:-540}
config=${CONFIG-configs/tuned.yaml}
obs=${OBS:-sensors}
groups=${NGROUPS:-2000}
rule=${RULE:-any}
seeds=${SEEDS:-0 1 2}
algos=${ALGOS:-td3 ddpg}
runs=${RUNS:-runs/hitl}
extra=(${EXTRA:-})
if [ -n "${EPISODES:-}" ]; then extra+=(--total-episodes "$EPISODES"); fi
mkdir -p "$out" "$runs"
out_abs=$(cd "$out" && pwd)
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
python3 -c "import jax, mujoco; print('jax', jax.__version__, 'mujoco', mujoco.__version__, jax.devices())"
cfg_flag=()
if [ -n "$config" ]; then cfg_flag=(--config "$config"); fi

train() {  # name, then train flags; in the background, bounded by the time limit
  local name=$1; shift
  if [ -f "$runs/$name/eval.json" ]; then echo "$name: done before, kept"; return; fi
  rm -rf "${runs:?}/$name"
  timeout "$limit" python3 -m uavjax.train --no-progress --obs "$obs" "${cfg_flag[@]}" \
    --run-dir "$runs/$name" "$@" "${extra[@]}" > "$runs/$name.log" 2>&1 &
}

if [ "$mode" = base ] || [ "$mode" = all ]; then
  for a in $algos; do for s in $seeds; do train "${a}_s$s" --algo "$a" --seed "$s"; done; done
  wait
  for a in $algos; do
    ds="$runs/${a}_dataset"
    if [ ! -f "$ds/classifier/classifier.json" ]; then
      rm -rf "$ds"
      python3 -m uavjax.collect "$runs/${a}_s0" --out "$ds" --groups "$groups" --no-depth \
        > "$runs/${a}_collect.log" 2>&1 \
      && python3 -m uavjax.label "$ds" --expert --rule "$rule" >> "$runs/${a}_collect.log" 2>&1 \
      && python3 -m uavjax.classifier train "$ds" "$ds/labels_expert.jsonl" \
        >> "$runs/${a}_collect.log" 2>&1
    fi
    tail -n 8 "$runs/${a}_collect.log"
  done
fi
if [ "$mode" = hitl ] || [ "$mode" = all ]; then
  for a in $algos; do for s in $seeds; do
    train "${a}_h_s$s" --algo "$a" --seed "$s" \
      --avoidance "classifier:$runs/${a}_dataset/classifier"
  done; done
  wait
fi
python3 benchmarks/hitl_table.py "$runs" | tee "$out/table.md"
(cd "$runs" && tar czf "$out_abs/hitl.tgz" \
  --exclude=checkpoints --exclude=groups.npz .)
for f in "$runs"/*.log; do echo "== $f"; tail -n 2 "$f"; done
