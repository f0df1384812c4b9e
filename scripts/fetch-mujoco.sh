#!/usr/bin/env bash
# Fetch libmujoco 3.17.0 from the PyPI wheel `mujoco==3.17.0` into third_party/mujoco/lib.
# Idempotent: does nothing when the library is already in place.
set -euo pipefail
VERSION=3.17.0
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
LIB_DIR="$ROOT/third_party/mujoco/lib"
if [[ -f "$LIB_DIR/libmujoco.so.$VERSION" && -L "$LIB_DIR/libmujoco.so" ]]; then
  exit 0
fi
PY="$(command -v python3 || command -v python || true)"
if [[ -z "$PY" ]]; then
  echo "fetch-mujoco: python3 with pip is needed to download the mujoco==$VERSION wheel" >&2
  exit 1
fi
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
if ! "$PY" -m pip download --quiet --no-deps --only-binary=:all: -d "$TMP" "mujoco==$VERSION"; then
  echo "fetch-mujoco: 'pip download mujoco==$VERSION' failed; check that the Python package index is reachable (pip config), or place libmujoco.so.$VERSION in $LIB_DIR by hand" >&2
  exit 1
fi
WHEEL="$(ls "$TMP"/mujoco-"$VERSION"-*.whl | head -n1)"
mkdir -p "$LIB_DIR"
"$PY" - "$WHEEL" "$LIB_DIR" "$VERSION" <<'PYEOF'
import sys, zipfile, os
wheel, out, version = sys.argv[1:]
name = f"mujoco/libmujoco.so.{version}"
with zipfile.ZipFile(wheel) as z:
    data = z.read(name)
tmp = os.path.join(out, f"libmujoco.so.{version}.tmp")
with open(tmp, "wb") as f:
    f.write(data)
os.chmod(tmp, 0o755)
os.replace(tmp, os.path.join(out, f"libmujoco.so.{version}"))
PYEOF
ln -sfn "libmujoco.so.$VERSION" "$LIB_DIR/libmujoco.so"
echo "fetch-mujoco: libmujoco $VERSION installed in $LIB_DIR"
