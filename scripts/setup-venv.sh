#!/usr/bin/env bash
# Create or refresh the project's Python environment at <repo>/.venv from the
# pinned requirements.txt. Idempotent: a stamp holding the sha256 of
# requirements.txt (and the interpreter used) makes a re-run with nothing
# changed a no-op.
#
# Env: PYTHON (default python3) is the interpreter the venv is made from. It
# must be the same CPython that the b4c binary embeds (pyo3 links the
# libpython of PYO3_PYTHON, else of `python3` on PATH), so the default is the
# same `python3` that the build sees.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
req="$root/requirements.txt"
stamp="$venv/.b4c-requirements.sha256"
python="${PYTHON:-python3}"

if ! command -v "$python" >/dev/null 2>&1; then
    echo "setup-venv: '$python' not found; install CPython 3 (with venv) or set PYTHON" >&2
    exit 1
fi

# The stamp records what the venv was built from: the requirements and the
# base interpreter. Either changing means a (re)install.
want="$(sha256sum "$req" | cut -d' ' -f1) $("$python" -c 'import sys; print(sys.base_prefix, sys.version.split()[0])')"
if [[ -f "$stamp" && -x "$venv/bin/python" && "$(cat "$stamp")" == "$want" ]]; then
    exit 0
fi

# A venv made from another interpreter is rebuilt rather than patched.
if [[ -d "$venv" && -f "$stamp" ]]; then
    old_base="$(cut -d' ' -f2- "$stamp")"
    new_base="${want#* }"
    if [[ "$old_base" != "$new_base" ]]; then
        echo "setup-venv: base interpreter changed ($old_base -> $new_base); recreating .venv" >&2
        rm -rf "$venv"
    fi
fi

if [[ ! -x "$venv/bin/python" ]]; then
    echo "setup-venv: creating $venv with $("$python" -c 'import sys; print(sys.executable)')" >&2
    "$python" -m venv "$venv"
fi

echo "setup-venv: installing $req" >&2
# --quiet hides progress, not errors; --disable-pip-version-check avoids a
# registry round trip and a nag line.
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$req"

# Written last, so an interrupted install is retried next time.
echo "$want" > "$stamp"
echo "setup-venv: done" >&2
