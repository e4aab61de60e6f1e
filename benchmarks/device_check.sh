#!/usr/bin/env bash
# The checks that need a CUDA device, in one call of a few minutes (docs/solver.md, "On a
# CUDA device"): on a machine with numba-cuda, numpy, scipy, matplotlib, xarray, pytest and
# hypothesis installed (labquake's other dependencies are not needed for these), from the
# repository's root:
#
#     OUT=/some/folder benchmarks/device_check.sh [full]
#
# 1. the tests marked gpu (the device's forces, rebuild and time loop against the CPU's,
#    and two device runs bit for bit), then the simulator and compiler tests of the same
#    file, and each kernel's registers and shared memory (kernels.json);
# 2. the host's preparation of the step's launches (benchmarks/bench_launch_host.py), then
#    `labquake bench --device cuda --quick --json` (and, with `full`, the whole device
#    bench with the S45 stretch), the figures beside the CPU's of the same machine.
# Everything it prints also goes to $OUT.
set -uo pipefail
OUT=${OUT:-/tmp/labquake-device}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
cd "$(dirname "$0")/.."
python3 -m pip install -q --no-deps --no-build-isolation -e . >"$OUT/install.log" 2>&1 \
    || { tail -20 "$OUT/install.log"; exit 1; }
python3 - <<'EOF' 2>&1 | tee "$OUT/device.txt"
from numba import cuda
d = cuda.get_current_device()
print("device:", d.name, "compute capability", d.compute_capability)
EOF
python3 -m pytest -q -p no:cacheprovider -m gpu tests/test_solver_cuda.py 2>&1 \
    | tee "$OUT/gpu_tests.log"
python3 -m pytest -q -p no:cacheprovider -m "not gpu" tests/test_solver_cuda.py 2>&1 \
    | tee "$OUT/simulator_tests.log"
# each kernel's PTX size, registers, spills and shared memory for sm_90 (ptxas)
python3 tests/_cuda_contact_check.py ptx >"$OUT/kernels.json" 2>"$OUT/kernels.log" \
    && tail -c 400 "$OUT/kernels.json"
# the host's preparation of the step's launches on this machine's CPU (about 30 s), beside
# the bench's launch probe, which measures what the device run actually pays
timeout 120 python3 benchmarks/bench_launch_host.py --repeats 3 2>&1 | tee "$OUT/launch_host.txt"
timeout 300 labquake bench --device cuda --quick --json >"$OUT/bench_quick.json" \
    2>"$OUT/bench_quick.log"
cat "$OUT/bench_quick.json"
if [ "${1:-}" = "full" ]; then
    timeout 420 labquake bench --device cuda --json >"$OUT/bench_full.json" \
        2>"$OUT/bench_full.log"
    cat "$OUT/bench_full.json"
fi
