#!/usr/bin/env bash
# Create (or update) the checkout's .venv with everything the nodes and the tests need.
# Re-runs pip only when requirements*.txt changed since the last successful install.
set -eu
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
stamp="$venv/.csmc_requirements.sha256"
want="$(cat "$root/requirements.txt" "$root/requirements-arm.txt" "$root/requirements-dev.txt" | sha256sum | cut -d' ' -f1)"
build_compiled() {  # Algorithm 1's hot loop in C, built in place; rebuilt when its source changes
  local src="$root/constrained_smc_ros/core/_algorithm1.c" cstamp="$venv/.csmc_algorithm1.sha256" csum so
  csum="$(cat "$src" "$root/setup.py" | sha256sum | cut -d' ' -f1)"
  so="$(ls "$root"/constrained_smc_ros/core/_algorithm1.*.so 2>/dev/null | head -n1 || true)"
  if [ -n "$so" ] && [ -f "$cstamp" ] && [ "$(cat "$cstamp")" = "$csum" ]; then
    return 0
  fi
  local tmp
  tmp="$(mktemp -d)"
  if (cd "$root" && "$venv/bin/python" setup.py -q build_ext --inplace -b "$tmp/lib" -t "$tmp/tmp") >"$tmp/log" 2>&1 \
      && ls "$root"/constrained_smc_ros/core/_algorithm1.*.so >/dev/null 2>&1; then
    echo "$csum" > "$cstamp"
  else
    echo "warning: could not compile constrained_smc_ros/core/_algorithm1.c (a C compiler is needed);" \
         "the controller runs its Python reference, 3 to 4 times slower per step:" >&2
    tail -n 5 "$tmp/log" >&2
  fi
  rm -rf "$tmp"
}
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  build_compiled
  exit 0
fi
python="${PYTHON:-python3}"
command -v "$python" >/dev/null || { echo "error: $python not found; install Python 3.10 to 3.14" >&2; exit 1; }
echo "creating the Python environment in $venv (first run only, about a minute)..." >&2
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip >&2
"$venv/bin/python" -m pip install --quiet -r "$root/requirements-dev.txt" >&2
echo "$want" > "$stamp"
build_compiled
