#!/usr/bin/env bash
# Identifier benchmark at N = 531441: steps/s fast vs dense, active nodes, model-file size.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
exec ./softfd run softfd_identify id_bench --json bench/results/id_bench.json "$@"
