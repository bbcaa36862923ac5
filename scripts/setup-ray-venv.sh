#!/usr/bin/env bash
# Create or refresh <repo>/.venv-ray, the Ray environment of
# scripts/ray_generate.py, from the pinned requirements-ray.txt (see
# setup-pinned-venv.sh). Env: PYTHON (default python3).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
exec bash "$root/scripts/setup-pinned-venv.sh" setup-ray-venv "$root/.venv-ray" "$root/requirements-ray.txt" ray "about a minute"
