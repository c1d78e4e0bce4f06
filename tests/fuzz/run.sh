#!/usr/bin/env bash
# Run den's libFuzzer harnesses (tests/fuzz/fuzz_*.cpp) on corpora seeded from ../shared/data, read in place.
# Usage: tests/fuzz/run.sh BUILD_DIR SECONDS [HARNESS...]
#   BUILD_DIR: a build configured with -DCMAKE_CXX_COMPILER=clang++ -DDEN_BUILD_FUZZERS=ON (and built: the
#              `fuzzers` target); SECONDS: each harness's run time; HARNESS: png exr ... (default: all).
# Corpora grow in BUILD_DIR/fuzz-corpus/<harness>, crashes land in BUILD_DIR/fuzz-artifacts/<harness>/.
# Prints one row per harness (seconds, executions, corpus size, result); exits 1 if any harness failed.
set -uo pipefail
BUILD=$(cd "$1" && pwd); SECONDS_EACH=$2; shift 2
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
SHARED=${DEN_SHARED:-$ROOT/../shared}
ALL=(png exr hdr mat tensor_file scene gltf diligent checkpoint saved_model observation_file)
NAMES=("${@:-${ALL[@]}}")
[ $# -eq 0 ] && NAMES=("${ALL[@]}")
D=$SHARED/data
# Seeds per harness: folders of ../shared/data (libFuzzer reads every file in them).
seeds() {
  case $1 in
    png) echo "$D/diligent/pmsData_crop/catPNG $D/gltf/BoxTextured $D/gltf/Duck" ;;
    exr|hdr) echo "$D/envmaps" ;;
    mat) for o in ball cat goblet pot1 pot2; do echo "$D/diligent/pmsData_crop/${o}PNG"; done ;;
    tensor_file) echo "$D/rgl" ;;
    gltf) echo "$D/gltf/Box $D/gltf/BoxTextured $D/gltf/Duck $D/gltf/Suzanne $D/gltf/DamagedHelmet" ;;
    *) echo "" ;;  # scene, diligent, checkpoint, saved_model, observation_file: the harness writes its own seeds
  esac
}
export DEN_FUZZ_SHARED=$SHARED
# ASan: report leaks; libFuzzer: 2 GB of RSS and 1 GB per allocation at most (a header that asks for more is a
# finding), 20 s per input at most.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
status=0
printf "%-12s %8s %12s %8s  %s\n" harness seconds executions corpus result
for name in "${NAMES[@]}"; do
  bin=$BUILD/fuzz/fuzz_$name
  corpus=$BUILD/fuzz-corpus/$name; artifacts=$BUILD/fuzz-artifacts/$name
  mkdir -p "$corpus" "$artifacts"
  log=$BUILD/fuzz-artifacts/$name.log
  if [ -n "$(seeds "$name")" ] && [ ! -d "$D" ]; then
    echo "fuzz: $D is missing: $name runs on its own corpus only" >&2
  fi
  existing=()
  for s in $(seeds "$name"); do [ -d "$s" ] && existing+=("$s"); done
  "$bin" -max_total_time="$SECONDS_EACH" -timeout=20 -rss_limit_mb=2048 -malloc_limit_mb=1024 -max_len=65536 \
         -artifact_prefix="$artifacts/" -print_final_stats=1 "$corpus" "${existing[@]}" > "$log" 2>&1
  rc=$?
  runs=$(grep -a -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
  took=$(grep -a -o 'Done [0-9]* runs in [0-9]* second' "$log" | grep -o 'in [0-9]*' | grep -o '[0-9]*' | tail -1)
  size=$(ls "$corpus" | wc -l)
  if [ $rc -eq 0 ]; then result=ok; else result="FAILED (exit $rc; see $log)"; status=1; fi
  printf "%-12s %8s %12s %8s  %s\n" "$name" "${took:-?}" "${runs:-?}" "$size" "$result"
done
exit $status
