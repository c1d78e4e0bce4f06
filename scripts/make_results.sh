#!/usr/bin/env bash
# Regenerates docs/results.md and docs/performance.md from nothing: runs every experiment the two pages report
# with the built program (build/den), keeps what each command printed and wrote, and formats the tables from
# that JSON (scripts/results_tables.py). Each table on the pages is preceded by the exact commands that produced
# its rows and followed by the machine and the commit they ran on.
#
# Usage: bash scripts/make_results.sh [--quick] [--out DIR] [--work DIR] [--threads N] [--data DIR] [--reuse]
#   --quick      shrink everything (10-s fits, one DiLiGenT object, Suzanne alone with 16 views at 256 x 256,
#                short benches) so that the whole script runs in a few minutes: a check of the script, not results
#   --out DIR    where results.md and performance.md go (default: docs)
#   --work DIR   where the runs' outputs go (default: out/make_results, or out/make_results_quick with --quick)
#   --threads N  den's --threads for every command (default: 2)
#   --data DIR   the shared data folder (default: ../shared/data from the repository's root)
#   --only LIST  run only these tables, comma-separated, of diligent, baselines, roundtrip, epoch, frontier, gather,
#                relight (default: all); the pages say which tables were left out
#   --objects L  the DiLiGenT objects, comma-separated, of ball16, ball, cat, goblet, pot1, pot2 (default: all six)
#   --meshes L   the round trips' meshes, comma-separated, of Suzanne, DamagedHelmet (default: both)
#   --reuse      keep the runs of an earlier invocation with the same --work whose command is the same and ended
#                with status 0 (to finish a run that stopped part way); every other run is made again
# The full run is long (its 24 DiLiGenT fits alone have 100-s budgets: 40 minutes); run nothing else beside it,
# since every fit has a time budget and the figures move with what else the machine runs. Each stage and command
# is printed as it starts.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
CALLER=$PWD
from_caller() {  # a folder given on the command line, relative to where the script was called from
  case "$1" in
    /*) echo "$1" ;;
    *) if [ "$CALLER" = "$ROOT" ]; then echo "$1"; else echo "$CALLER/$1"; fi ;;
  esac
}

QUICK=0
OUT=docs
WORK=""
THREADS=2
DATA=../shared/data
REUSE=0
ONLY=",diligent,baselines,roundtrip,epoch,frontier,gather,relight,"
OBJECTS_ARG=""
MESHES_ARG=""
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) QUICK=1 ;;
    --out) OUT=$(from_caller "${2:?--out needs a folder}"); shift ;;
    --work) WORK=$(from_caller "${2:?--work needs a folder}"); shift ;;
    --threads) THREADS=${2:?--threads needs a number}; shift ;;
    --data) DATA=$(from_caller "${2:?--data needs a folder}"); shift ;;
    --reuse) REUSE=1 ;;
    --only) ONLY=",${2:?--only needs a list of tables},"; shift ;;
    --objects) OBJECTS_ARG=${2:?--objects needs a list}; shift ;;
    --meshes) MESHES_ARG=${2:?--meshes needs a list}; shift ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "make_results: unknown argument '$1' (--help lists the options)" >&2; exit 2 ;;
  esac
  shift
done
[ -n "$WORK" ] || { [ "$QUICK" = 1 ] && WORK=out/make_results_quick || WORK=out/make_results; }
cd "$ROOT"  # every command runs from the repository's root (build/den, ../shared/data)

DEN=build/den
die() { echo "make_results: $*" >&2; exit 1; }
[ -x "$DEN" ] && [ -x build/den-core ] ||
  die "$ROOT/$DEN (and build/den-core beside it) not found: build den first (bash scripts/setup.sh)"
"$DEN" --help > /dev/null 2>&1 || die "$ROOT/$DEN --help fails: the build is broken"
[ -x /usr/bin/python3 ] || die "/usr/bin/python3 not found: it formats the tables"
[[ "$THREADS" =~ ^[0-9]+$ ]] || die "--threads expects a whole number, got '$THREADS'"
DILIGENT="$DATA/diligent"
for f in "$DILIGENT/pmsData/ballPNG" "$DILIGENT/pmsData_crop/pot1PNG" "$DATA/gltf/Suzanne/Suzanne.gltf" \
         "$DATA/rgl/paper_white_rgb.bsdf" "$DATA/envmaps/venice_sunset_1k.exr"; do
  [ -e "$f" ] || die "shared data missing: $f (--data names the shared data folder)"
done

# What each stage runs. The full run: den fit's defaults (100-s budget) on the six shared DiLiGenT objects; round
# trips of Suzanne and DamagedHelmet with 64 views at 512 x 512, texture 512 x 512, three materials (one
# measured, two presets), seed 0, co-located and point lights; the frontier at its two smallest budgets (5 and
# 10 s) on pot1 and cat. --quick: 10-s budgets and one object, Suzanne co-located with 16 views at 256 x 256.
MATERIALS="$DATA/rgl/paper_white_rgb.bsdf,red-plastic,gold-metal"
ENVMAP="$DATA/envmaps/venice_sunset_1k.exr"
if [ "$QUICK" = 1 ]; then
  FIT_BUDGET=(--seconds 10)
  OBJECTS=(ball)
  MESHES=(Suzanne)
  LIGHTS=(colocated)
  SYNTH_SIZE=(--views 16 --image-size 256 --texture-size 256)
  TEXTURE=(--texture-size 256)
  EPOCH_ARGS=(--epochs 2)
  FRONTIER_OBJECTS=(ball)
  FRONTIER_SECONDS=5
  RELIGHT_ARGS=(--view 7 --size 128 --env-samples 16)
else
  FIT_BUDGET=()
  OBJECTS=(ball16 ball cat goblet pot1 pot2)
  MESHES=(Suzanne DamagedHelmet)
  LIGHTS=(colocated point)
  SYNTH_SIZE=(--views 64 --image-size 512 --texture-size 512)
  TEXTURE=()
  EPOCH_ARGS=(--epochs 5)
  FRONTIER_OBJECTS=(pot1 cat)
  FRONTIER_SECONDS=10
  RELIGHT_ARGS=(--view 7)
fi

[ -z "$OBJECTS_ARG" ] || IFS=, read -r -a OBJECTS <<< "$OBJECTS_ARG"
[ -z "$MESHES_ARG" ] || IFS=, read -r -a MESHES <<< "$MESHES_ARG"
for t in ${ONLY//,/ }; do
  case "$t" in diligent|baselines|roundtrip|epoch|frontier|gather|relight) ;;
    *) echo "make_results: --only: unknown table '$t'" >&2; exit 2 ;; esac
done
wanted() { [[ "$ONLY" == *",$1,"* ]]; }  # whether --only keeps table $1

folder() {  # a DiLiGenT object's folder
  case "$1" in
    ball16) echo "$DILIGENT/pmsData/ballPNG" ;;
    *) echo "$DILIGENT/pmsData_crop/$1PNG" ;;
  esac
}
mesh_file() {
  case "$1" in
    Suzanne) echo "$DATA/gltf/Suzanne/Suzanne.gltf" ;;
    DamagedHelmet) echo "$DATA/gltf/DamagedHelmet/DamagedHelmet.glb" ;;
  esac
}

mkdir -p "$WORK" "$OUT"
COMMIT=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
if [ "$COMMIT" = unknown ]; then DIRTY=unknown
elif [ -n "$(git status --porcelain --untracked-files=no 2>/dev/null)" ]; then DIRTY=dirty
else DIRTY=clean; fi
CPU=$(sed -n 's/^model name[[:space:]]*:[[:space:]]*//p' /proc/cpuinfo | head -n 1)
CORES=$(nproc)

rundir() { echo "$WORK/$1/$2.$3"; }  # TABLE ROW ROLE: the folder of one run

quote() {  # the words as a shell command: words of plain characters as they are, the others quoted by printf %q
  local word out=()
  for word in "$@"; do
    if [[ "$word" =~ ^[A-Za-z0-9_./:=,+@%-]+$ ]]; then out+=("$word"); else out+=("$(printf '%q' "$word")"); fi
  done
  echo "${out[*]}"
}

# run TABLE ROW ROLE -- COMMAND...: runs COMMAND from the repository's root, its stdout to stdout.json and its
# stderr to stderr.log in $(rundir TABLE ROW ROLE), beside command.txt (the command as a shell would take it) and status.txt
# (exit status, wall seconds, commit, machine, load); the folder's name goes to TABLE/order, which orders the
# table's rows. A failed command stops the script with the end of its stderr.
run() {
  local table=$1 row=$2 role=$3
  shift 4
  local dir
  dir=$(rundir "$table" "$row" "$role")
  local command
  command=$(quote "$@")
  if [ "$REUSE" = 1 ] && grep -qx "rc=0" "$dir/status.txt" 2> /dev/null &&
     [ "$(cat "$dir/command.txt" 2> /dev/null)" = "$command" ]; then
    echo "  reused: $command"
  else
    rm -rf "$dir"
    mkdir -p "$dir"
    echo "$command" > "$dir/command.txt"
    echo "  $command"
    local load t0 t1 rc
    load=$(cut -d' ' -f1 /proc/loadavg)
    t0=$(date +%s.%N)
    set +e
    "$@" > "$dir/stdout.json" 2> "$dir/stderr.log"
    rc=$?
    set -e
    t1=$(date +%s.%N)
    {
      echo "rc=$rc"
      echo "wall_s=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.2f", b - a }')"
      echo "commit=$COMMIT"
      echo "tree=$DIRTY"
      echo "cpu=$CPU"
      echo "cores=$CORES"
      echo "threads=$THREADS"
      echo "load1=$load"
    } > "$dir/status.txt"
    if [ "$rc" -ne 0 ]; then
      echo "make_results: the command above failed (exit status $rc); the end of its stderr ($dir/stderr.log):" >&2
      tail -n 20 "$dir/stderr.log" >&2
      exit 1
    fi
    echo "    done in $(sed -n 's/^wall_s=//p' "$dir/status.txt") s"
  fi
  echo "$row.$role" >> "$WORK/$table/order"
}

START=$(date +%s)
stage_number=0
STAGES=$(echo ${ONLY//,/ } | wc -w)
stage() {
  stage_number=$((stage_number + 1))
  echo "make_results: stage $stage_number/$STAGES: $* ($(( $(date +%s) - START )) s in)"
}
# A table's runs start afresh unless --reuse keeps them; its order file lists this invocation's runs alone.
for t in diligent baselines roundtrip epoch frontier gather relight; do
  [ "$REUSE" = 1 ] || rm -rf "${WORK:?}/$t"
  mkdir -p "$WORK/$t"
  : > "$WORK/$t/order"
done

echo "make_results: $([ "$QUICK" = 1 ] && echo "quick check" || echo "full run"); den $ROOT/$DEN at $COMMIT ($DIRTY);" \
     "outputs under $WORK; pages to $OUT"

if wanted diligent; then
stage "DiLiGenT, DEN at den fit's defaults (${OBJECTS[*]})"
for o in "${OBJECTS[@]}"; do
  d=$(rundir diligent "$o" fit)
  run diligent "$o" fit -- "$DEN" --threads "$THREADS" fit --data "$(folder "$o")" "${FIT_BUDGET[@]}" \
      --out "$d/out" --json --no-progress
done
fi

if wanted baselines; then
stage "DiLiGenT, the baselines IO, DSC and ACLS at the same budget (${OBJECTS[*]})"
for o in "${OBJECTS[@]}"; do
  for m in io dsc acls; do
    d=$(rundir baselines "$o" "$m")
    run baselines "$o" "$m" -- "$DEN" --threads "$THREADS" fit --method "$m" --data "$(folder "$o")" \
        "${FIT_BUDGET[@]}" --out "$d/out" --json --no-progress
  done
done
fi

if wanted roundtrip; then
stage "3D round trips: den synth, then den fit at its defaults (${MESHES[*]}; lights ${LIGHTS[*]})"
for mesh in "${MESHES[@]}"; do
  for lights in "${LIGHTS[@]}"; do
    row="$mesh-$lights"
    s=$(rundir roundtrip "$row" synth)
    run roundtrip "$row" synth -- "$DEN" --threads "$THREADS" synth --mesh "$(mesh_file "$mesh")" \
        --materials "$MATERIALS" "${SYNTH_SIZE[@]}" --lights "$lights" --seed 0 --out "$s/out"
    d=$(rundir roundtrip "$row" fit)
    run roundtrip "$row" fit -- "$DEN" --threads "$THREADS" fit --data "$s/out/scene.json" "${FIT_BUDGET[@]}" \
        "${TEXTURE[@]}" --out "$d/out" --json --no-progress
  done
done
fi

if wanted epoch; then
stage "den bench epoch on pot1"
run epoch pot1 bench -- "$DEN" --threads "$THREADS" bench epoch --data "$(folder pot1)" "${EPOCH_ARGS[@]}"
fi

if wanted frontier; then
stage "den bench frontier up to $FRONTIER_SECONDS s (${FRONTIER_OBJECTS[*]})"
for o in "${FRONTIER_OBJECTS[@]}"; do
  d=$(rundir frontier "$o" bench)
  run frontier "$o" bench -- "$DEN" --threads "$THREADS" bench frontier --data "$(folder "$o")" \
      --seconds "$FRONTIER_SECONDS" --out "$d/out"
done
fi

if wanted gather; then
stage "den bench gather on the Suzanne captures"
for lights in "${LIGHTS[@]}"; do
  s=$(rundir roundtrip "Suzanne-$lights" synth)
  run gather "Suzanne-$lights" bench -- "$DEN" --threads "$THREADS" bench gather --data "$s/out/scene.json" \
      "${TEXTURE[@]}"
done
fi

if wanted relight; then
stage "den bench relight on the Suzanne fits"
for lights in "${LIGHTS[@]}"; do
  d=$(rundir roundtrip "Suzanne-$lights" fit)
  run relight "Suzanne-$lights" bench -- "$DEN" --threads "$THREADS" bench relight --model "$d/out" \
      --envmap "$ENVMAP" "${RELIGHT_ARGS[@]}"
done

fi
echo "make_results: writing $OUT/results.md and $OUT/performance.md"
quick_flag=()
[ "$QUICK" = 1 ] && quick_flag=(--quick)
/usr/bin/python3 scripts/results_tables.py --work "$WORK" --out "$OUT" "${quick_flag[@]}"
echo "make_results: done in $(( $(date +%s) - START )) s"
