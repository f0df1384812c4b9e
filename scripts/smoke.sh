#!/usr/bin/env bash
# End-to-end smoke training (CI): train → checkpoint → eval → fine-tune on the other robot →
# eval, plus the error paths a user meets first. A few thousand steps: minutes, not hours.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=target/release/pegrl
OUT="$(mktemp -d)"
trap 'rm -rf "$OUT"' EXIT

echo "== smoke: train UR5e from scratch"
$BIN train --robot ur5e --steps 2500 --seed 1 --out "$OUT/ur5e.mpk" --demos 5 \
  --eval-every 1250 --eval-episodes 3 --checkpoint-every 1000 --quiet
test -s "$OUT/ur5e.mpk" && test -s "$OUT/ur5e.csv"
test "$(grep -c '^demo,' "$OUT/ur5e.csv")" = 5
test -s "$OUT/ur5e.buffer" && test -s "$OUT/ur5e.demos"

echo "== smoke: resume it for 500 more steps (same log)"
lines_before=$(wc -l < "$OUT/ur5e.csv")
$BIN train --robot ur5e --steps 3000 --seed 1 --out "$OUT/ur5e.mpk" --resume \
  --eval-every 0 --eval-episodes 3 --quiet
test "$(wc -l < "$OUT/ur5e.csv")" -gt "$lines_before"
test "$(grep -c '^demo,' "$OUT/ur5e.csv")" = 5   # a resumed run takes no new demonstrations

echo "== smoke: evaluate it"
$BIN eval --robot ur5e --model "$OUT/ur5e.mpk" --episodes 3 --json > "$OUT/eval.json"
grep -q '"episodes": 3' "$OUT/eval.json"

echo "== smoke: fine-tune on the Panda (input untouched)"
sum_before=$(sha256sum "$OUT/ur5e.mpk" | cut -d' ' -f1)
$BIN train --robot panda --init "$OUT/ur5e.mpk" --steps 1000 --seed 2 --demos 3 \
  --out "$OUT/panda_from_ur5e.mpk" --eval-every 0 --eval-episodes 3 --quiet
test "$(sha256sum "$OUT/ur5e.mpk" | cut -d' ' -f1)" = "$sum_before"
test "$(grep -c '^demo,' "$OUT/panda_from_ur5e.csv")" = 3   # fine-tuning takes its own demonstrations
$BIN eval --robot panda --model "$OUT/panda_from_ur5e.mpk" --episodes 3

echo "== smoke: bad input is one line and exit code 2 (and an existing checkpoint is never overwritten)"
for args in "train --robot ur5e --steps 10 --out $OUT/ur5e.mpk" "eval --robot kuka" "eval --model $OUT/missing.mpk" "train --robot panda --init $OUT/eval.json --steps 10 --out $OUT/x.mpk"; do
  set +e
  msg=$($BIN $args 2>&1 >/dev/null); code=$?
  set -e
  echo "  pegrl $args -> $code: $msg"
  test "$code" -eq 2
  test "$(printf '%s\n' "$msg" | wc -l)" -eq 1
done
echo "== smoke: study --train (three tiny runs, their best agents shipped into the folder, then the report)"
$BIN study --train --seed 3 --checkpoints "$OUT/study" --out "$OUT/results" --episodes 2 \
  --ur5e-steps 600 --panda-steps 600 --finetune-steps 600 > "$OUT/study.txt"
for m in ur5e panda panda_from_ur5e; do
  test -s "$OUT/study/$m.mpk" && test -s "$OUT/study/$m.csv" && test -s "$OUT/study/train/$m.best.mpk"
done
grep -q "UR5e model fine-tuned on Panda" "$OUT/results/study.md"
test -s "$OUT/results/training_curves.png"
echo "smoke: ok"
