#!/usr/bin/env bash
# Create or refresh <repo>/.venv-torch, the PyTorch environment of
# scripts/torch_epoch.py (the reference `make bench-torch` times next to
# `b4c bench train`), from the pinned requirements-torch.txt. Idempotent:
# a stamp with the sha256 of the requirements (and the interpreter) makes a
# re-run with nothing changed a no-op. Env: PYTHON (default python3).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv-torch"
req="$root/requirements-torch.txt"
stamp="$venv/.b4c-requirements.sha256"
python="${PYTHON:-python3}"

if ! command -v "$python" >/dev/null 2>&1; then
    echo "setup-torch-venv: '$python' not found; install CPython 3 (with venv) or set PYTHON" >&2
    exit 1
fi
want="$(sha256sum "$req" | cut -d' ' -f1) $("$python" -c 'import sys; print(sys.base_prefix, sys.version.split()[0])')"
if [[ -f "$stamp" && -x "$venv/bin/python" && "$(cat "$stamp")" == "$want" ]]; then
    exit 0
fi
if [[ -d "$venv" ]]; then
    rm -rf "$venv"
fi
echo "setup-torch-venv: creating $venv and installing $req (about 5 GB, a few minutes)" >&2
"$python" -m venv "$venv"
# --no-deps: the file pins the whole closure, so pip resolves nothing.
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-cache-dir --no-deps -r "$req"
"$venv/bin/python" -c 'import torch, numpy'
echo "$want" > "$stamp"
echo "setup-torch-venv: done" >&2
