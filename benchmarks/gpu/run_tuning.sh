#!/usr/bin/env bash
# GPU run (device tool, one H100): gradient tuning benchmark only (benchmarks/tuning.py).
# Data and wheels as in run_filter.sh.
set -uo pipefail
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site2 .whl2/*.whl || exit 1
export PYTHONPATH=/tmp/site2:$PWD PYTHONUNBUFFERED=1 ACS_JAX_DATA=$PWD/.device_data
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee $OUT/gpu.txt
timeout 420 python3 benchmarks/tuning.py --device gpu --json $OUT/tuning_gpu.json 2>&1 | tee $OUT/tuning.log
