#!/usr/bin/env bash
# The README's pictures, from the shipped checkpoints, into docs/media/: for one fixed start,
# each arm's agent inserting and the UR5e agent's zero-shot attempt on the Panda, each as an
# animated close-up (every 2nd learning step, 400×300) and as its trace plot; plus a wide
# still of each arm. Rerun after the checkpoints change (`make media`).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-target/release/pegrl}
OUT=docs/media
START=${START:-1}
mkdir -p "$OUT"

# film NAME ROBOT CHECKPOINT: the GIF and the trace plot of one episode.
film() {
  "$BIN" render --robot "$2" --model "checkpoints/$3" --start "$START" \
    --every 2 --width 400 --height 300 --out "$OUT/$1.gif"
  "$BIN" trace --robot "$2" --model "checkpoints/$3" --start "$START" --plot "$OUT/$1-trace.png"
}
film ur5e ur5e ur5e.mpk
film panda panda panda.mpk
film ur5e-on-panda panda ur5e.mpk

for robot in ur5e panda; do
  "$BIN" render --robot "$robot" --start "$START" --shot wide --frame 0 \
    --width 400 --height 300 --out "$OUT/$robot-wide.png"
done
ls -l "$OUT"
