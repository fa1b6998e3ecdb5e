#!/usr/bin/env bash
# Wheel smoke test: build the wheel from a clean copy of the checkout, install it
# into a fresh virtual environment outside the checkout, and run the installed
# application from a folder outside it: `plugins`, `demo angel`, a `propagate`
# with an edits file, and a GUI screenshot under Xvfb. Any failure stops the
# script with "wheel-smoke: FAILED: <step>" and keeps the scratch folder.
#   bash .ci/wheel-smoke.sh            (PY=python3.11 to choose the interpreter)
#   KEEP_SMOKE=1 bash .ci/wheel-smoke.sh   keeps the scratch folder (screenshot) on success
set -euo pipefail
REPO="$(cd "$(dirname "$0")/.." && pwd)"
PY="${PY:-python3}"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/appedit-wheel-smoke.XXXXXX")"
STEP="set-up"
START=$SECONDS

finish() {
    local status=$?
    if [ "$status" -ne 0 ]; then
        echo "wheel-smoke: FAILED: $STEP (exit $status); files kept in $WORK" >&2
    elif [ "${KEEP_SMOKE:-0}" = 1 ]; then
        echo "wheel-smoke: files kept in $WORK"
    else
        rm -rf "$WORK"
    fi
}
trap finish EXIT
step() { STEP="$*"; echo "== wheel-smoke [$((SECONDS - START)) s]: $STEP"; }

step "clean copy of the checkout (the files git tracks, as a fresh clone has them)"
mkdir -p "$WORK/src" "$WORK/dist" "$WORK/run"
(cd "$REPO" && git ls-files -z --cached --others --exclude-standard) \
    | (cd "$REPO" && while IFS= read -r -d '' f; do [ -f "$f" ] && printf '%s\0' "$f"; done) \
    | (cd "$REPO" && xargs -0 cp --parents -t "$WORK/src")

step "fresh virtual environment in $WORK/venv"
"$PY" -m venv "$WORK/venv"
BIN="$WORK/venv/bin"

step "build the wheel"
"$BIN/python" -m pip wheel -q --no-deps -w "$WORK/dist" "$WORK/src"
WHEEL="$(ls "$WORK"/dist/appedit_viz-*.whl)"
rm -rf "$WORK/src"  # nothing of the checkout is left to import by accident

step "install $(basename "$WHEEL")[gui]"
"$BIN/python" -m pip install -q --no-compile "$WHEEL[gui]"  # no .pyc pass over vtk, Qt ...

cd "$WORK/run"
unset PYTHONPATH
export QT_QPA_PLATFORM=xcb

step "the installed package is the one imported"
"$BIN/python" - "$WORK/venv" <<'PY'
import sys
from pathlib import Path
import appedit_builtins, appedit_viz
venv = Path(sys.argv[1]).resolve()
for module in (appedit_viz, appedit_builtins):
    where = Path(module.__file__).resolve()
    if venv not in where.parents:
        sys.exit(f"{module.__name__} imported from {where}, not from {venv}")
PY

step "appedit-viz plugins"
"$BIN/appedit-viz" plugins | tee plugins.txt
if grep -q FAILED plugins.txt; then exit 1; fi
for name in ward lafortune npz obj_mesh angel patches; do
    grep -qw "$name" plugins.txt || { echo "plugin $name not listed" >&2; exit 1; }
done

step "appedit-viz demo angel (the shipped Spot mesh and MERL fits)"
"$BIN/appedit-viz" -q demo angel --out angel.npz
"$BIN/appedit-viz" info angel.npz

step "appedit-viz propagate on a demo with an edits file"
"$BIN/appedit-viz" -q demo patches --size 64 --out patches.npz
"$BIN/python" - <<'PY'
import json
import numpy as np
from appedit_viz.materials import load_material
ds, _ = load_material("patches.npz")
patch, labels = ds.extras["patch"], ds.extras["labels"]
edits = {"constraints": [
    {"name": "paint", "samples": np.flatnonzero(patch == 0)[:10].tolist(),
     "edit": {"kd": {"scale": 0.5}}},
    {"name": "keep", "samples": np.flatnonzero(labels == 0)[::400].tolist()}]}
with open("edits.json", "w") as fh:
    json.dump(edits, fh)
PY
"$BIN/appedit-viz" -q propagate patches.npz --edits edits.json --out edited.npz
"$BIN/python" - <<'PY'
import sys
import numpy as np
from appedit_viz.materials import load_material
before, _ = load_material("patches.npz")
after, _ = load_material("edited.npz")
labels = before.extras["labels"]
ratio = after.params[:, 0] / before.params[:, 0]
paint, rest = np.median(ratio[labels == 1]), np.median(ratio[labels == 0])
print(f"kd_r ratio: painted material {paint:.3f} (want 0.5), the other {rest:.3f} (want 1)")
if abs(paint - 0.5) > 0.05 or abs(rest - 1.0) > 0.01:
    sys.exit("the edit did not propagate to the painted material only")
PY

step "appedit-viz gui --layout graph-analysis --screenshot, under Xvfb"
# a smaller angel: the window builds its graph before the screenshot
"$BIN/appedit-viz" -q demo angel --size 20000 --out angel-small.npz
xvfb-run -a -s "-screen 0 1600x1000x24" \
    "$BIN/appedit-viz" gui angel-small.npz --layout graph-analysis --screenshot shot.png
"$BIN/python" - <<'PY'
import sys
import imageio.v3 as iio
import numpy as np
image = iio.imread("shot.png")[..., :3]
colours, counts = np.unique(image.reshape(-1, 3), axis=0, return_counts=True)
top = counts.max() / counts.sum()
print(f"screenshot {image.shape[1]}x{image.shape[0]}: {len(colours)} colours, "
      f"the commonest covers {100 * top:.0f} %")
if len(colours) < 500 or top > 0.8:
    sys.exit("the screenshot is (nearly) one colour: nothing was drawn")
PY
cp shot.png "${SMOKE_SCREENSHOT:-$WORK/shot.png}" 2>/dev/null || true

step "passed in $((SECONDS - START)) s"
