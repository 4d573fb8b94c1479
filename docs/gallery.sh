#!/usr/bin/env bash
# Rebuild the gallery (docs/gallery/*.png) on the CPU:
#   bash docs/gallery.sh            # ~6 min on 2 cores
# 1. Each paper scene's first frame at full size (2.5 mm), its ice and water surfaces ray-traced
#    (python -m icecarve_viz.gallery; the time per frame goes to benchmarks/results/raytrace_frames.csv).
# 2. Each scene run at the small size for its default duration: the last side view (particles, air by temperature)
#    and a ray-traced still of the final ice surface; videos and meshes are left out of the repo.
set -euo pipefail
cd "$(dirname "$0")/.."
out=docs/gallery
mkdir -p "$out"
python -m icecarve_viz.gallery --out "$out" --device cpu
for name in teapot viscosity_x5 convection_on floating symbol icicles split; do
  python -m icecarve_viz "$name" --frames 12 --out "$out" --mesh --device cpu
  rm -f "$out/$name.mp4" "$out/$name.gif" "$out/${name}_ice.obj" "$out/${name}_first.png" "$out/${name}_middle.png"
done
# 8-bit palette PNGs: a third of the size, no visible loss
python - <<'PY'
from pathlib import Path
from PIL import Image
for p in Path("docs/gallery").glob("*.png"):
    if not p.name.endswith("_first_full.png"):  # already palette images, dithered
        Image.open(p).convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT,
                                              dither=Image.Dither.FLOYDSTEINBERG).save(p, optimize=True)
PY
