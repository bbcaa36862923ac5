#!/usr/bin/env bash
# `b4c bench train` and its PyTorch reference (scripts/torch_epoch.py, both
# of torch's paths: nn.LSTM and a stepped LSTMCell) side by side on the same
# machine and thread count, back to back, REPEATS times, so a load that
# comes and goes hits both alike. Prints every run's JSON line, then one
# summary line: the medians over the repeats of each side's per-epoch
# median (wall) and CPU time, and b4c's over the faster torch path.
# Env: B4C (the b4c binary), THREADS (2), REPEATS (5), EPOCHS (30),
# FOLDS (passed to both when set). Not in CI.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
b4c="${B4C:-$root/target/release/b4c}"
py="$root/.venv-torch/bin/python"
threads="${THREADS:-2}"
repeats="${REPEATS:-5}"
epochs="${EPOCHS:-30}"
folds=()
if [[ -n "${FOLDS:-}" ]]; then
    folds=(--folds "$FOLDS")
fi
if [[ ! -x "$b4c" ]]; then
    echo "bench-torch: no b4c binary at $b4c (build it, or set B4C)" >&2
    exit 1
fi
bash "$root/scripts/setup-torch-venv.sh"
out="$(mktemp)"
trap 'rm -f "$out"' EXIT
for ((r = 1; r <= repeats; r++)); do
    "$b4c" bench train --threads "$threads" --epochs "$epochs" "${folds[@]}" | tee -a "$out"
    for impl in fused cell; do
        "$py" "$root/scripts/torch_epoch.py" --impl "$impl" --threads "$threads" --epochs "$epochs" "${folds[@]}" | tee -a "$out"
    done
done
"$py" - "$out" <<'PY'
import json, statistics, sys
runs = [json.loads(l) for l in open(sys.argv[1]) if l.startswith("{")]
def side(pred):
    rs = [r for r in runs if pred(r)]
    return {
        "runs": len(rs),
        "epoch_ms_median": statistics.median(r["epoch_ms_median"] for r in rs),
        "cpu_ms_per_epoch_median": statistics.median(r["cpu_ms_per_epoch"] for r in rs),
    }
ours = side(lambda r: r["bench"] == "train")
torch = {impl: side(lambda r, i=impl: r["bench"] == "train-torch" and r["impl"] == i) for impl in ("fused", "cell")}
best = min(torch.values(), key=lambda s: s["epoch_ms_median"])
best_cpu = min(torch.values(), key=lambda s: s["cpu_ms_per_epoch_median"])
print(json.dumps({
    "bench": "train-side-by-side",
    "threads": runs[0]["threads"],
    "b4c": ours,
    "torch": torch,
    "b4c_over_torch_wall": ours["epoch_ms_median"] / best["epoch_ms_median"],
    "b4c_over_torch_cpu": ours["cpu_ms_per_epoch_median"] / best_cpu["cpu_ms_per_epoch_median"],
    "load_average_1m": [r["load_average_1m"] for r in runs],
}))
PY
