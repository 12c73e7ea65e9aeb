#!/usr/bin/env bash
# One run of the tuning protocol (docs/table1_protocol.md), start to kept trials:
#   bash studies/tuning_run.sh REWARD CANDIDATE SEED [OUT]
# trains runs/tune/<name> (resumes it when its checkpoint is there), exports the final checkpoint to
# checkpoints/tuning/<name>.pt, flies the validation protocol into OUT/<name>.csv and the 50k / 100k
# snapshots into OUT/snapshots/<name>.csv, and copies the run's scalar logs to OUT/logs/<name>/.
# OUT defaults to studies/data/tuning. Run it from the repository root with the venv active.
# TRAIN_TREE=DIR trains with the code of another checkout (a worktree pinned at the protocol's commit,
# so that every seed of a candidate trains with the same code); export and flights use this one.
# SNAPSHOTS=0 skips the snapshots' flights (the learning curves fly seeds 0-2 only).
set -euo pipefail
reward=$1 cand=$2 seed=$3 out=${4:-studies/data/tuning}
export MUJOCO_GL=${MUJOCO_GL:-egl} PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}

name=$(python -c "from vertinav.eval.tuning import run_name; print(run_name('$reward', '$cand', $seed))")
mapfile -t recipe < <(python -c "from vertinav.eval.tuning import reward_recipe; print('\n'.join(reward_recipe('$reward')))")
mapfile -t over < <(python -c "from vertinav.eval.tuning import overrides; print('\n'.join(overrides('$cand')))")
run=$PWD/runs/tune/$name
echo "$(date -u +%FT%TZ) start $name"

resume=()
[ -f "$run/checkpoint.pt" ] && resume=(checkpoint.resume=true)
(cd "${TRAIN_TREE:-.}" && PYTHONPATH=$PWD python recipes/d3qn.py "${recipe[@]}" "${over[@]}" threads=1 seed="$seed" name="$name" run_dir="$run" "${resume[@]}")

python recipes/export_policy.py src="$run/checkpoint.pt" dst="checkpoints/tuning/$name.pt"
python recipes/evaluate.py --config-name validation '~methods' "+methods={$name: checkpoints/tuning/$name.pt}" \
    record.trials=0 jobs=1 threads=1 out_dir="runs/tune_eval/$name"
mkdir -p "$out/snapshots" "$out/logs"
cp "runs/tune_eval/$name/trials.csv" "$out/$name.csv"

rm -rf "$out/logs/$name" && cp -r "$run/logs" "$out/logs/$name"
if [ "${SNAPSHOTS:-1}" = 0 ]; then echo "$(date -u +%FT%TZ) end $name"; exit 0; fi
group=${name%_s*}
snaps=()
for f in 50000 100000; do
    python recipes/export_policy.py src="$run/snapshots/frames_$(printf %07d $f).pt" \
        dst="runs/tune_eval/${group}_f${f}_s$seed.pt"
    snaps+=("${group}_f${f}_s$seed: runs/tune_eval/${group}_f${f}_s$seed.pt")
done
python recipes/evaluate.py --config-name validation '~methods' "+methods={${snaps[0]}, ${snaps[1]}}" \
    record.trials=0 jobs=1 threads=1 out_dir="runs/tune_eval/${name}_snapshots"
cp "runs/tune_eval/${name}_snapshots/trials.csv" "$out/snapshots/$name.csv"
echo "$(date -u +%FT%TZ) end $name"
