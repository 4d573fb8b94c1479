#!/usr/bin/env bash
# The GPU measurements and CUDA tests, in modes that each fit one device call of < 10 min (the stages' kill
# timeouts below bound each mode; the sums are in the usage text). Run from a checkout on a machine with a CUDA
# GPU where warp-lang can use it:
#
#   bash benchmarks/gpu_run.sh [--out DIR] MODE [MODE ARGS]
#
# DIR defaults to $OUT. Everything lands under DIR/r and is packed into DIR/results.tgz after every stage: a device
# call returns only a few files from its output folder, and a run cut off by the time limit keeps what it finished.
# Results are written there, not into benchmarks/results/: copy them in, or merge them with the --import-results
# option of benchmarks.gpu_throughput and benchmarks.extremes.
# Modes whose results are already in benchmarks/results/ were removed; git history has them with the code they
# measured.
set -u

MODES="column ladder untried-paths throughput-1m env-rates throughput-views-untried throughput-views-tests
tests-views-env throughput-sizes reorder long"

usage() {
  cat <<'EOF'
usage: bash benchmarks/gpu_run.sh [--out DIR] MODE [MODE ARGS]

DIR: where results go (default: $OUT). MODE, with the sum of its stages' kill timeouts:
  column                    the column level on CUDA: its tests (tests/test_column.py, the batched == single
                            test), then env rates of column and surface_flux at N = 1..256 in one run, then its
                            ladder row (benchmarks.speed_accuracy --levels column) (480 s)
  ladder                    the speed/accuracy ladder (benchmarks.speed_accuracy, every level with its 2.5 mm
                            reference), the trace policy at every level (benchmarks.transfer), then the SPH levels'
                            heat under a still emitter at 2.5 and 1.25 mm (benchmarks.jet_heat) (570 s)
  untried-paths             CUDA tests of the paths CPU CI cannot check (agreement with the CPU, API, graph
                            replay), then the defaults at 1M particles against Warp's example, per pass (230 s)
  throughput-1m             the same two stages, the 1M measurement first: for a call with little device time
                            left (230 s)
  env-rates                 packed views and launch variants per pass at 1M; batched == single and graph replay,
                            SPH basics on CUDA; env rates at the surface_flux preset (with the host-time split)
                            and at the paper preset (410 s)
  throughput-views-untried  defaults at 262k and 1M against the example; packed views per pass at 1M; the tests
                            of untried-paths (300 s)
  throughput-views-tests [env]
                            defaults at 262k and 1M against the example; packed views per pass at 1M; agreement,
                            SPH basics and API tests; batched tests (480 s); env: + surface_flux env rates (540 s)
  tests-views-env           agreement, SPH basics and API tests; batched tests; packed views per pass at 262k and
                            1M; surface_flux env rates (510 s)
  throughput-sizes [gs]     defaults at 64k, 262k, 1M and 4M against the example (per pass); paper env rates with
                            the default reordering, never and every 64 substeps (420 s); gs: + the substep with
                            Warp's grid-stride launches at 262k and 1M (510 s)
  reorder                   defaults at 64k..4M against the example; reordering by cell every 16 and 64
                            substeps; paper env rates at 256 worlds (470 s; benchmarks/results/reorder_h100.md)
  long LEVEL WORLDS [SECONDS]
                            one 1000-env-step episode of LEVEL (e.g. paper) as WORLDS (1 or 4) batched worlds for
                            SECONDS (default 520) of stepping (SECONDS + 60 s); a cut run leaves its checkpoint in
                            DIR/r/ckpt: put it under benchmarks/results/ckpt/ and the next call goes on from it
EOF
}

die() {  # a usage error: message, the usage text, exit status 2
  echo "gpu_run.sh: $*" >&2
  usage >&2
  exit 2
}

# Arguments first: a wrong call fails before anything touches the GPU or the output folder.
out="${OUT:-}"
while [ $# -gt 0 ]; do
  case "$1" in
  -o | --out) [ $# -ge 2 ] || die "$1 needs a folder"; out="$2"; shift 2 ;;
  --out=*) out="${1#--out=}"; shift ;;
  -h | --help) usage; exit 0 ;;
  --) shift; break ;;
  -*) die "unknown option $1" ;;
  *) break ;;
  esac
done
[ $# -ge 1 ] || die "no mode given; the modes are: $(echo $MODES)"
mode="$1"; shift
case " $(echo $MODES) " in
*" $mode "*) ;;
*) die "unknown mode '$mode'; the modes are: $(echo $MODES)" ;;
esac
case "$mode" in
throughput-views-tests) [ $# -eq 0 ] || [ "$*" = env ] || die "$mode takes no argument or 'env', got: $*" ;;
throughput-sizes) [ $# -eq 0 ] || [ "$*" = gs ] || die "$mode takes no argument or 'gs', got: $*" ;;
long)
  [ $# -ge 2 ] && [ $# -le 3 ] || die "long needs LEVEL WORLDS [SECONDS], got: $*"
  case "$2" in 1 | 4) ;; *) die "long: WORLDS must be 1 or 4, got $2" ;; esac
  [[ "${3:-520}" =~ ^[0-9]+$ ]] || die "long: SECONDS must be a whole number, got $3"
  ;;
*) [ $# -eq 0 ] || die "$mode takes no arguments, got: $*" ;;
esac
[ -n "$out" ] || die "no output folder: pass --out DIR or set \$OUT"
mkdir -p "$out" || die "cannot create the output folder $out"
OUT="$(cd "$out" && pwd)"
cd "$(dirname "$0")/.." || exit 1  # the repository root: python -m benchmarks.* / tools.*, and the tests

export PYTHONUNBUFFERED=1
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"  # sim and icecarve_env from this checkout, installed or not
gpu="$(nvidia-smi --query-gpu=name --format=csv,noheader | head -1 | tr ' ' '-')"
export ICECARVE_MACHINE="${ICECARVE_MACHINE:-$gpu}"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt" 2>&1
R="$OUT/r"
mkdir -p "$R"; cp "$OUT/gpu.txt" "$R/"
pack() { tar czf "$OUT/results.tgz" -C "$R" . ; echo "[$(date +%T)] packed after $1"; }

# Stages shared by the modes; the first argument of each is its kill timeout [s].
st_throughput() {  # benchmarks.gpu_throughput (example included) at the given particle counts
  local t=$1; shift
  timeout "$t" python3 -m benchmarks.gpu_throughput --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R" \
    --particles "$@" > "$R/gpu_throughput.log" 2>&1; pack throughput
}
st_gather() {  # tools.gather_layout (packed views; launch variants: grid-stride, no register cap against the passes'
  # own 64-register cap) at the given particle counts
  local t=$1; shift
  timeout "$t" python3 -m tools.gather_layout --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R" \
    --particles "$@" --max-registers > "$R/gather_layout.log" 2>&1; pack "gather layout"
}
st_cuda_tests() {  # the given test files on CUDA
  local t=$1; shift
  ICECARVE_TEST_DEVICE=cuda:0 timeout "$t" python3 -m pytest -q -s -p no:cacheprovider "$@" > "$R/gpu_tests.log" 2>&1
  tail -n 3 "$R/gpu_tests.log"; pack tests
}
st_batched_tests() {  # batched == single (fresh lists) and the sort_interval default on CUDA
  ICECARVE_TEST_DEVICE=cuda:0 timeout "$1" python3 -m pytest -q -s -p no:cacheprovider \
    -k "match_single or same_seeds or sort_interval or graph_replay" tests/test_batched.py > "$R/gpu_tests_batched.log" 2>&1
  tail -n 3 "$R/gpu_tests_batched.log"; pack "batched tests"
}
st_env_surface_flux() {  # env rates at the surface-flux preset, N = 1..256
  timeout "$1" python3 -m benchmarks.env_throughput --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R" \
    --presets surface_flux --n-envs 1 16 64 256 --steps 30 --max-seconds 3 > "$R/env_throughput_sf.log" 2>&1
  pack "env surface_flux"
}
st_env_paper() {  # env rates at the paper preset, N = 1..256
  timeout "$1" python3 -m benchmarks.env_throughput --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R" \
    --presets paper --n-envs 1 16 64 256 --steps 4 --max-seconds 4 > "$R/env_throughput.log" 2>&1; pack "env paper"
}
st_summary() {
  grep -h -E "FAILED|passed|failed|env-steps|identical|DIFFER| ms$|ms/substep|x \(target" "$R"/*.log "$R"/*.md \
    2>/dev/null | head -60
}
# The CUDA tests of the GPU paths that CPU CI cannot check: agreement with the CPU, the API, graph replay against
# eager steps.
UNTRIED=(tests/test_agreement.py tests/test_api.py tests/test_batched.py::test_cuda_graph_replay_matches_eager_steps)

case "$mode" in
column)
  st_cuda_tests 240 tests/test_column.py "tests/test_batched.py::test_vector_env_matches_single_envs_with_the_same_seeds[column]"
  timeout 150 python3 -m benchmarks.env_throughput --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R" \
    --presets column surface_flux --n-envs 1 16 64 256 --steps 400 --max-seconds 12 > "$R/env_throughput.log" 2>&1
  pack "env column"
  timeout 90 python3 -m benchmarks.speed_accuracy --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R" \
    --levels column > "$R/speed_accuracy.log" 2>&1; pack ladder
  st_summary
  ;;
ladder)
  timeout 230 python3 -m benchmarks.speed_accuracy --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R" \
    > "$R/speed_accuracy.log" 2>&1; pack ladder
  timeout 170 python3 -m benchmarks.transfer --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R" \
    --name transfer_gpu --levels surface_flux sph_air sph_air_convection paper reference \
    > "$R/transfer.log" 2>&1; pack transfer
  timeout 170 python3 -m benchmarks.jet_heat --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R" \
    --name jet_heat_gpu --levels sph_air@0.0025 sph_air@0.00125 paper@0.0025 sph_air_convection@0.0025 \
    sph_air+air@0.0025 sph_air+air@0.00125 > "$R/jet_heat.log" 2>&1; pack "jet heat"
  grep -h -E "particles|level" "$R"/*.log | head -40
  ;;
untried-paths)
  st_cuda_tests 130 "${UNTRIED[@]}"
  st_throughput 100 1048576
  st_summary
  ;;
throughput-1m)  # the measurement first, so a call cut short still brings it back
  st_throughput 100 1048576
  st_cuda_tests 130 "${UNTRIED[@]}"
  st_summary
  ;;
env-rates)
  st_gather 80 1048576
  st_batched_tests 100
  st_cuda_tests 90 tests/test_sph_basics.py
  st_env_surface_flux 60
  st_env_paper 80
  st_summary
  ;;
throughput-views-untried)
  st_throughput 120 262144 1048576
  st_gather 70 1048576
  st_cuda_tests 110 "${UNTRIED[@]}"
  st_summary
  ;;
throughput-views-tests)  # most wanted first
  st_throughput 130 262144 1048576
  st_gather 80 1048576
  st_cuda_tests 170 tests/test_agreement.py tests/test_sph_basics.py tests/test_api.py
  st_batched_tests 100
  [ "${1:-}" = env ] && st_env_surface_flux 60
  st_summary
  ;;
tests-views-env)  # the CUDA tests of the lean launches (sim.kernels.MODULE_OPTIONS), packed views and fused heat +
  # surface flux first, then what they make faster
  st_cuda_tests 170 tests/test_agreement.py tests/test_sph_basics.py tests/test_api.py
  st_batched_tests 120
  st_gather 150 262144 1048576
  st_env_surface_flux 70
  st_summary
  ;;
throughput-sizes)
  st_throughput 240 65536 262144 1048576 4194304
  st_env_paper 120
  timeout 60 python3 -m benchmarks.env_throughput --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R/sort" \
    --presets paper --n-envs 16 64 --steps 4 --max-seconds 3 --sort-interval 0 64 > "$R/env_throughput_sort.log" 2>&1
  pack "env paper sort"
  [ "${1:-}" = gs ] && { timeout 90 python3 -m benchmarks.gpu_throughput --device cuda:0 \
    --machine "$ICECARVE_MACHINE" --out "$R/gs" --particles 262144 1048576 --skip-example --grid-stride \
    > "$R/gpu_throughput_gs.log" 2>&1
    pack "grid stride"; }
  st_summary
  ;;
reorder)  # whether reordering the arrays by cell pays, where the list writes are a large part of a build
  timeout 200 python3 -m benchmarks.gpu_throughput --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R" \
    > "$R/gpu_throughput.log" 2>&1; pack throughput
  for S in 16 64; do
    timeout 60 python3 -m benchmarks.gpu_throughput --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R/sort" \
      --particles 262144 1048576 --skip-example --sort-interval $S >> "$R/gpu_throughput_sort.log" 2>&1; pack "sort $S"
  done
  timeout 150 python3 -m benchmarks.env_throughput --device cuda:0 --machine "$ICECARVE_MACHINE" --out "$R" \
    --presets paper --n-envs 256 --steps 10 --max-seconds 3 > "$R/env_throughput.log" 2>&1; pack "env paper 256"
  grep -h -E "ms/substep|env-steps" "$R"/*.log | head -40
  ;;
long)  # resumable: benchmarks.extremes saves a checkpoint when cut by --max-seconds and resumes from it
  level="$1"; worlds="$2"; seconds="${3:-520}"
  mkdir -p "$R/ckpt"; cp benchmarks/results/ckpt/*.npz "$R/ckpt/" 2>/dev/null
  case "$worlds" in 1) which="$level: 1 world" ;; *) which="$level: 4 worlds" ;; esac
  timeout $(( seconds + 60 )) python3 -m benchmarks.extremes --device cuda:0 --machine "$ICECARVE_MACHINE" \
    --out "$R" --sph-steps 1000 --max-seconds "$seconds" --checkpoint-dir "$R/ckpt" --only "$which" \
    > "$R/extremes_long.log" 2>&1; pack "long $level $worlds"
  grep -h -E "resumed|stable|FAILED|refused" "$R"/*.log | head -20
  ;;
esac
exit 0
