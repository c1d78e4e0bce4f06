#!/usr/bin/env bash
# Makes docs/images/overview.png, the README's picture: a held-out photograph of the built-in capture, den's fit
# of it rendered under the same light, and the fit relit under an environment map it never saw.
# Needs build/den, ../shared/data/envmaps and ImageMagick (apt-get install imagemagick).
# Usage: bash scripts/make_overview.sh [output.png]   (default: docs/images/overview.png)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-docs/images/overview.png}
command -v montage > /dev/null || { echo "make_overview: ImageMagick's montage not found" >&2; exit 1; }
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
build/den fit --epochs 200 --seconds 0 --io-start 0 --out "$T/fit" --no-progress > /dev/null
build/den relight --model "$T/fit" --view 7 --envmap ../shared/data/envmaps/venice_sunset_1k.exr --env-samples 2048 \
  --samples-per-pixel 16 --out "$T/env" > /dev/null
for f in "$T/fit/images/test_light7_photo.png" "$T/fit/images/test_light7_render.png" "$T/env/view_007_envmap.png"; do
  convert "$f" -filter point -resize 400% "$T/$(basename "$f" .png)_big.png"
done
mkdir -p "$(dirname "$OUT")"
montage -label 'photograph (held-out light)' "$T/test_light7_photo_big.png" \
        -label "den's fit, rendered" "$T/test_light7_render_big.png" \
        -label 'relit: an environment map' "$T/view_007_envmap_big.png" \
        -tile 3x1 -geometry +8+8 -background white -pointsize 14 "$OUT"
echo "make_overview: wrote $OUT"
