#!/usr/bin/env bash
# Every GPU measurement the open issues wait for, in order of priority, for one device call
# of at most 10 minutes (the `run` tool of docs/performance.md's sessions). Each stage has
# its own time guard, writes into $OUT as it goes, and the later stages are skipped when
# the call's time runs out: rerun with STAGES="..." for the rest.
#
#   PREV=.bench/prev bash benchmarks/gpu_session.sh          # carry .bench/prev (and .dev/whl)
#
# PREV: an export of the revision to time against (git archive REV mjxswarm | tar -x -C DIR),
#       for the same-call comparison every change to traced code needs (default: none).
# EXTRA: more trees for the comparison, "NAME=DIR NAME=DIR" (e.g. branches not yet merged).
# STAGES: which stages, in order (default: all of them):
#   compare   benchmarks/gpu_compare.py PREV vs this tree at 65,536 and 1,024 arenas (issue 14)
#   gputests  pytest -m gpu tests/test_gpu.py (the kernel bit for bit, the speed floor)
#   cold      the paper sweep twice from a cold process, compile cache on (issue 14, item 4)
#   scaling   benchmarks/bench_scaling.py --gpu (issue 17)
#   calibrate python -m mjxswarm.calibrate at the file's full size (issue 11)
#   tuners    benchmarks/bench_tuners.py --sim, peers from .dev/whl (issue 16)
#   macro     benchmarks/macro_pso.py --mode gpu (issue 18)
set -uo pipefail
cd "$(dirname "$0")/.."
export PYTHONUNBUFFERED=1 PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
OUT=${OUT:-/tmp/gpu_session}; mkdir -p "$OUT"
T0=$(date +%s); LIM=${LIM:-570}
left() { echo $(( LIM - ($(date +%s) - T0) )); }
stage() { [ "$(left)" -gt 20 ] && [[ " ${STAGES:-compare gputests cold scaling calibrate tuners macro} " == *" $1 "* ]]; }
say() { echo "[$(( $(date +%s) - T0 )) s] $*" | tee -a "$OUT/session.log"; }

nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/card.txt"
git rev-parse --short HEAD 2>/dev/null | tee "$OUT/revision.txt" || true

if stage compare; then
  say "compare at 65,536 and 1,024 arenas"
  trees="main=$PWD ${EXTRA:-}"; [ -n "${PREV:-}" ] && trees="prev=$PREV $trees"
  timeout "$(left)" python benchmarks/gpu_compare.py --batch 65536 --repeats 3 \
    --json "$OUT/compare_65536.json" $trees 2>&1 | tail -5 | tee "$OUT/compare_65536.txt"
  timeout "$(left)" python benchmarks/gpu_compare.py --batch 1024 --repeats 3 \
    --json "$OUT/compare_1024.json" $trees 2>&1 | tail -5 | tee "$OUT/compare_1024.txt"
fi
if stage gputests; then
  say "gpu tests"
  timeout "$(left)" python -m pytest -m gpu tests/test_gpu.py -s -p no:cacheprovider -n 0 -rs -q \
    -W ignore::DeprecationWarning 2>&1 | tail -8 | tee "$OUT/gpu_tests.txt"
fi
if stage cold; then
  for i in 1 2; do
    say "paper sweep from a cold process, run $i (cache $OUT/cache)"
    s=$(date +%s.%N)
    MJXSWARM_CACHE_DIR=$OUT/cache timeout "$(left)" python -m mjxswarm.sweep sweeps/paper.toml \
      --out "/tmp/gpu_session_sweep$i" --quiet > /dev/null 2>&1
    echo "run $i: $(python -c "print(round($(date +%s.%N) - $s, 2))") s wall" | tee -a "$OUT/cold_sweep.txt"
  done
fi
if stage scaling; then
  say "scaling"
  timeout "$(left)" python benchmarks/bench_scaling.py --gpu --out "$OUT/scaling_gpu.json" 2>&1 \
    | tail -20 | tee "$OUT/scaling.txt"
fi
if stage calibrate; then
  say "calibration"
  timeout "$(left)" python -m mjxswarm.calibrate --out "$OUT/calibration" 2>&1 \
    | grep -v Warning | tee "$OUT/calibration.log"
fi
if stage tuners; then
  say "tuners on the simulator"
  if [ -d .dev/whl ]; then
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site \
      .dev/whl/*.whl && PYTHONPATH=/tmp/site:$PYTHONPATH timeout "$(left)" \
      python benchmarks/bench_tuners.py --sim --out "$OUT/bench_sim" 2>&1 | tail -20 | tee "$OUT/tuners.txt"
  else
    say "skipped: no .dev/whl (the peers' wheels)"
  fi
fi
if stage macro; then
  say "macroscopic warm start"
  timeout "$(left)" python benchmarks/macro_pso.py --mode gpu 2>&1 | tail -10 | tee "$OUT/macro_pso.txt"
fi
say "done"
