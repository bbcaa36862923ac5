#!/usr/bin/env bash
# Create or refresh a Python environment from a fully pinned requirements
# file: the shared body of setup-ray-venv.sh and setup-torch-venv.sh.
# Idempotent: a stamp with the sha256 of the requirements (and the
# interpreter) makes a re-run with nothing changed a no-op.
# Usage: setup-pinned-venv.sh NAME VENV_DIR REQUIREMENTS IMPORTS SIZE [PIP_FLAG ...]
#   NAME: how messages call it; IMPORTS: the modules to import as a check
#   (comma-separated, as in an import statement); SIZE: what the install
#   costs, for the message. Env: PYTHON (default python3).
set -euo pipefail

if [[ $# -lt 5 ]]; then
    echo "usage: setup-pinned-venv.sh NAME VENV_DIR REQUIREMENTS IMPORTS SIZE [PIP_FLAG ...]" >&2
    exit 2
fi
name="$1" venv="$2" req="$3" imports="$4" size="$5"
shift 5
stamp="$venv/.b4c-requirements.sha256"
python="${PYTHON:-python3}"

if ! command -v "$python" >/dev/null 2>&1; then
    echo "$name: '$python' not found; install CPython 3 (with venv) or set PYTHON" >&2
    exit 1
fi
if [[ ! -f "$req" ]]; then
    echo "$name: $req is missing" >&2
    exit 1
fi
want="$(sha256sum "$req" | cut -d' ' -f1) $("$python" -c 'import sys; print(sys.base_prefix, sys.version.split()[0])')"
if [[ -f "$stamp" && -x "$venv/bin/python" && "$(cat "$stamp")" == "$want" ]]; then
    exit 0
fi
if [[ -d "$venv" ]]; then
    rm -rf "$venv"
fi
echo "$name: creating $venv and installing $req ($size)" >&2
"$python" -m venv "$venv"
# --no-deps: the file pins the whole closure, so pip resolves nothing.
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps "$@" -r "$req"
"$venv/bin/python" -c "import $imports"
echo "$want" > "$stamp"
echo "$name: done" >&2
