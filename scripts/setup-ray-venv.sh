#!/usr/bin/env bash
# Create or refresh <repo>/.venv-ray, the Ray environment of
# scripts/ray_generate.py, from the pinned requirements-ray.txt. Idempotent:
# a stamp with the sha256 of the requirements (and the interpreter) makes a
# re-run with nothing changed a no-op. Env: PYTHON (default python3).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv-ray"
req="$root/requirements-ray.txt"
stamp="$venv/.b4c-requirements.sha256"
python="${PYTHON:-python3}"

if ! command -v "$python" >/dev/null 2>&1; then
    echo "setup-ray-venv: '$python' not found; install CPython 3 (with venv) or set PYTHON" >&2
    exit 1
fi
want="$(sha256sum "$req" | cut -d' ' -f1) $("$python" -c 'import sys; print(sys.base_prefix, sys.version.split()[0])')"
if [[ -f "$stamp" && -x "$venv/bin/python" && "$(cat "$stamp")" == "$want" ]]; then
    exit 0
fi
if [[ -d "$venv" ]]; then
    rm -rf "$venv"
fi
echo "setup-ray-venv: creating $venv and installing $req (about a minute)" >&2
"$python" -m venv "$venv"
# --no-deps: the file pins the whole closure, so pip resolves nothing.
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps -r "$req"
"$venv/bin/python" -c 'import ray' 
echo "$want" > "$stamp"
echo "setup-ray-venv: done" >&2
