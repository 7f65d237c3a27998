#!/usr/bin/env bash
# Run the whole test suite; creates the Python environment on first use.
set -eu
root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
"$root/tools/ensure_venv.sh"
cd "$root"
exec "$root/.venv/bin/python" -m pytest "$@"
