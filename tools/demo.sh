#!/usr/bin/env bash
# demo.sh - the README's main job (make demo): plim-sensor on its built-in
# simulated axis, Modbus RTU over a virtual serial line (socat), polled by
# the host tools, each reading checked against the true position.
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/python tools/demo_axis.py "$@"
