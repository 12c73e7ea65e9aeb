#!/usr/bin/env bash
# One randomised-training run of the sim-to-real study (docs/deploy.md, "Randomisation that survives it"):
#   bash studies/randomised_run.sh CONFIG SEED [OUT]
# trains runs/randomised/<CONFIG>_s<SEED> from the recipe <CONFIG> (recipes/config or studies/config) (resumes it when its checkpoint is
# there), exports it to checkpoints/randomised/<CONFIG>_s<SEED>.pt and flies the validation protocol into
# OUT/<CONFIG>_s<SEED>.csv (OUT defaults to studies/data/randomised). Run it from the repository root with the
# venv active; TRAIN_TREE=DIR trains with the code of another checkout (a worktree pinned at a commit).
set -euo pipefail
config=$1 seed=$2 out=${3:-studies/data/randomised}
export MUJOCO_GL=${MUJOCO_GL:-egl} PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
name=${config}_s$seed
run=$PWD/runs/randomised/$name
echo "$(date -u +%FT%TZ) start $name"
resume=()
[ -f "$run/checkpoint.pt" ] && resume=(checkpoint.resume=true)
(cd "${TRAIN_TREE:-.}" && PYTHONPATH=$PWD python recipes/d3qn.py --config-dir studies/config --config-name "$config" \
    seed="$seed" name="$name" run_dir="$run" "${resume[@]}")
python recipes/export_policy.py src="$run/checkpoint.pt" dst="checkpoints/randomised/$name.pt"
python recipes/evaluate.py --config-name validation '~methods' "+methods={$name: checkpoints/randomised/$name.pt}" \
    record.trials=0 jobs=1 threads=1 out_dir="runs/randomised_eval/$name"
mkdir -p "$out/logs"
cp "runs/randomised_eval/$name/trials.csv" "$out/$name.csv"
rm -rf "$out/logs/$name" && cp -r "$run/logs" "$out/logs/$name"
echo "$(date -u +%FT%TZ) end $name"
