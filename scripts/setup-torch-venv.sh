#!/usr/bin/env bash
# Create or refresh <repo>/.venv-torch, the PyTorch environment of
# scripts/torch_epoch.py (the reference `make bench-torch` times next to
# `b4c bench train`), from the pinned requirements-torch.txt (see
# setup-pinned-venv.sh). Env: PYTHON (default python3).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
exec bash "$root/scripts/setup-pinned-venv.sh" setup-torch-venv "$root/.venv-torch" "$root/requirements-torch.txt" "torch, numpy" "about 5 GB, a few minutes" --no-cache-dir
