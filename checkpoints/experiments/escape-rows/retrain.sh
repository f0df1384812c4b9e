#!/usr/bin/env bash
# Retrain one committed run of checkpoints/seeds-reflex-range with the same recipe and seed, to
# log its periodic evaluations with the stall escape (eval_cell_escape and eval_escape rows);
# a retrain learns the same, so merge.py then adds those rows to the committed log.
#   usage: retrain.sh RECIPE SEED OUTDIR     (RECIPE: panda | ur5e | panda_from_ur5e)
# One start per validation (the committed runs' validations and picks are kept), straight
# through: a resumed run does not learn the same.
set -euo pipefail
root="$(cd "$(dirname "$0")/../../.." && pwd)"
recipe="$1" seed="$2" out="$3"
here="checkpoints/experiments/escape-rows"
case "$recipe" in
  panda) args=(--recipe configs/recipes/panda.toml) ;;
  ur5e) args=(--recipe "$here/ur5e.toml") ;;
  panda_from_ur5e) args=(--recipe "$here/panda_from_ur5e.toml"
                         --init "checkpoints/seeds-actor-lr/seed$seed/ur5e.best.mpk") ;;
  *) echo "unknown recipe '$recipe' (panda | ur5e | panda_from_ur5e)" >&2; exit 2 ;;
esac
cd "$root"
exec target/release/pegrl train "${args[@]}" --seed "$seed" --validation-episodes 1 \
  --out "$out/seed$seed/$recipe.mpk"
