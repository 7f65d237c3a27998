#!/usr/bin/env bash
# Create (or update) the checkout's .venv with everything the nodes and the tests need.
# Re-runs pip only when requirements*.txt changed since the last successful install.
set -eu
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
stamp="$venv/.csmc_requirements.sha256"
want="$(cat "$root/requirements.txt" "$root/requirements-arm.txt" "$root/requirements-dev.txt" | sha256sum | cut -d' ' -f1)"
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
python="${PYTHON:-python3}"
command -v "$python" >/dev/null || { echo "error: $python not found; install Python 3.10 to 3.14" >&2; exit 1; }
echo "creating the Python environment in $venv (first run only, about a minute)..." >&2
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip >&2
"$venv/bin/python" -m pip install --quiet -r "$root/requirements-dev.txt" >&2
echo "$want" > "$stamp"
