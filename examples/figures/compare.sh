#!/usr/bin/env bash
# The same frame three ways: igloo (no noise), the Embree estimator given about the same CPU
# time (noisy), and a converged Embree reference, each with the CPU time it took, into a
# folder (default docs/compare) with the times in times.md.
#
#   examples/figures/compare.sh [OUT_DIR] [EQUAL_TIME_RAYS] [REFERENCE_RAYS]
#
# EQUAL_TIME_RAYS (default 10) is the Embree ray count per sample whose CPU time matches
# igloo's (through its cache) on this frame; the script prints both times, so check them and
# rerun with another count if your machine differs. REFERENCE_RAYS defaults to 256 per sample
# (4,096 a pixel). The frame is 16 samples per pixel, so the hair is anti-aliased.
# Needs the `embree` feature's system library (libembree-dev, see .ci/setup).
set -euo pipefail
cd "$(dirname "$0")/../.."

out=${1:-docs/compare}
equal_rays=${2:-10}
reference_rays=${3:-256}
frame=(--lighting ao --width 240 --height 162 --spp 16)
mkdir -p "$out"

cargo build --release --features embree --example render
render=target/release/examples/render

# CPU seconds (user + system) of one command, on stdout; the command's own output to stderr.
cpu_seconds() {
    local me=$BASHPID start end
    start=$(awk '{print $14 + $15 + $16 + $17}' "/proc/$me/stat")
    "$@" >&2
    end=$(awk '{print $14 + $15 + $16 + $17}' "/proc/$me/stat")
    echo "$(((end - start) / $(getconf CLK_TCK)))"
}

igloo=$(cpu_seconds "$render" "${frame[@]}" --out "$out/igloo.png")
equal=$(cpu_seconds "$render" "${frame[@]}" --estimator embree --rays "$equal_rays" \
    --out "$out/embree-equal-time.png")
reference=$(cpu_seconds "$render" "${frame[@]}" --estimator embree --rays "$reference_rays" \
    --out "$out/reference.png")

{
    echo "| image | estimator | CPU seconds |"
    echo "|---|---|---|"
    echo "| igloo.png | igloo, the render host's defaults (its cache) | $igloo |"
    echo "| embree-equal-time.png | Embree, $equal_rays rays a sample | $equal |"
    echo "| reference.png | Embree, $reference_rays rays a sample | $reference |"
} >"$out/times.md"
cat "$out/times.md"
