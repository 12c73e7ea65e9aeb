#!/usr/bin/env bash
# One seed of a recipe candidate (studies/config/<CONFIG>.yaml), trained alone and flown on the validation maps:
#   bash studies/candidate_run.sh CONFIG SEED [OUT]
# trains runs/candidates/<CONFIG>_s<SEED> under /usr/bin/time (its wall time and peak memory into the run's
# time.txt), exports it to runs/candidates/<CONFIG>_s<SEED>.pt and flies the validation protocol into
# OUT/<CONFIG>_s<SEED>.csv (OUT defaults to studies/data/candidates); the run's scalar logs and time.txt go to
# OUT/logs/<CONFIG>_s<SEED>/. FLY=bg flies in the background (the next seed's training starts at once).
# Run it from the repository root with the venv active.
set -euo pipefail
config=$1 seed=$2 out=${3:-studies/data/candidates}
export MUJOCO_GL=${MUJOCO_GL:-egl} PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
name=${config}_s$seed
run=$PWD/runs/candidates/$name
mkdir -p "$out/logs" "$(dirname "$run")"
echo "$(date -u +%FT%TZ) start $name"
/usr/bin/time -v -o "$run.time.txt" python recipes/d3qn.py --config-dir studies/config --config-name "$config" \
    seed="$seed" name="$name" run_dir="$run"
fly() {
    python recipes/export_policy.py src="$run/checkpoint.pt" dst="$run.pt"
    python recipes/evaluate.py --config-name validation '~methods' "+methods={$name: $run.pt}" \
        record.trials=0 jobs=1 threads=1 out_dir="runs/candidates_eval/$name" > "runs/candidates_eval/$name.log" 2>&1
    cp "runs/candidates_eval/$name/trials.csv" "$out/$name.csv"
    rm -rf "$out/logs/$name" && cp -r "$run/logs" "$out/logs/$name" && cp "$run.time.txt" "$out/logs/$name/time.txt"
    echo "$(date -u +%FT%TZ) flown $name"
}
mkdir -p runs/candidates_eval
if [ "${FLY:-fg}" = bg ]; then fly & else fly; fi
echo "$(date -u +%FT%TZ) trained $name"
