#!/usr/bin/env bash
# FEM simulator benchmark: steps/s, real-time factor, cost breakdown and tip response per mesh.
# Figures go to BENCHMARKS.md; JSON and PNG to bench/results/.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
exec ./softfd run softfd_sim sim_bench --json bench/results/sim_bench.json \
  --plot bench/results/sim_tip_response.png "$@"
