#!/usr/bin/env python3
"""Generate a b4c synthetic data set on a Ray cluster: one Ray task per shard.

Ray is the scheduler; each task runs the b4c binary's worker on one shard
(`b4c generate-worker --out DIR --shard K`), which writes that shard's
episodes and manifest lines into DIR exactly as `b4c generate` does. So the
data set is the same, byte for byte, as a local run with the same options,
and a run cut short continues where it stopped when started again.

    .venv-ray/bin/python scripts/ray_generate.py --b4c target/release/b4c \
        --out DIR --episodes 700 [--address HOST:PORT] [b4c generate options]

Steps:
  1. `b4c generate --plan-only ...` prepares DIR (dataset.json, repair of a
     previous run) and lists the shards still to make;
  2. one Ray task per such shard (1 CPU each) runs the worker;
  3. `b4c dataset finalize DIR` checks every file and writes the manifest in
     index order.

Every node must see the b4c binary, the project's .venv (libsumo) and DIR at
the same paths (a shared file system); --work-dir (the network cache) should
be node-local or shared, either works.
"""

import argparse
import json
import os
import subprocess
import sys


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--b4c", required=True, help="path of the b4c binary (same path on every node)")
    p.add_argument("--out", required=True, help="data set directory (shared by every node)")
    p.add_argument("--episodes", required=True, type=int)
    p.add_argument("--address", default=None, help="Ray cluster address (HOST:PORT); default: start a local Ray")
    p.add_argument("--scenario", default=None)
    p.add_argument("--seed", default=None)
    p.add_argument("--set", action="append", default=[], metavar="KNOB=VALUE")
    p.add_argument("--mix", default=None, choices=["brain4cars", "scenario"])
    p.add_argument("--shard-size", default=None)
    p.add_argument("--work-dir", default=None)
    return p.parse_args(argv)


def generate_options(a):
    """The options that decide the data set, passed to `b4c generate`."""
    opts = ["--out", os.path.abspath(a.out), "--episodes", str(a.episodes)]
    if a.scenario:
        opts += ["--scenario", os.path.abspath(a.scenario)]
    if a.seed is not None:
        opts += ["--seed", str(a.seed)]
    for s in a.set:
        opts += ["--set", s]
    if a.mix:
        opts += ["--mix", a.mix]
    if a.shard_size is not None:
        opts += ["--shard-size", str(a.shard_size)]
    if a.work_dir:
        opts += ["--work-dir", os.path.abspath(a.work_dir)]
    return opts


def main(argv):
    a = parse_args(argv)
    b4c = os.path.abspath(a.b4c)
    plan = subprocess.run([b4c, "generate", "--plan-only"] + generate_options(a), capture_output=True, text=True)
    if plan.returncode != 0:
        sys.stderr.write(plan.stderr)
        return plan.returncode or 1
    plan = json.loads(plan.stdout)
    todo = plan["todo_shards"]
    out = plan["out"]
    work_dir = plan["work_dir"]

    import ray  # only the driver needs Ray; importing it late keeps --help fast

    ray.init(address=a.address, log_to_driver=False, include_dashboard=False)

    @ray.remote(num_cpus=1, max_retries=2)
    def shard_task(shard):
        # A retried task redoes only what its killed attempt had not made
        # durable: the worker skips episodes already on disk.
        r = subprocess.run(
            [b4c, "generate-worker", "--out", out, "--shard", str(shard), "--work-dir", work_dir],
            capture_output=True,
            text=True,
        )
        written = sum(1 for line in r.stdout.splitlines() if '"event":"written"' in line)
        return {"shard": shard, "returncode": r.returncode, "written": written, "stderr": r.stderr[-2000:]}

    pending = [shard_task.remote(k) for k in todo]
    failed = []
    written = 0
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for res in ray.get(done):
            written += res["written"]
            if res["returncode"] != 0:
                failed.append(res)
                sys.stderr.write(f"shard {res['shard']} failed: {res['stderr'].strip()}\n")
    ray.shutdown()

    fin = subprocess.run([b4c, "dataset", "finalize", out], capture_output=True, text=True)
    sys.stderr.write(fin.stderr)
    summary = {
        "out": out,
        "episodes": a.episodes,
        "shards_scheduled": len(todo),
        "shards_failed": [f["shard"] for f in failed],
        "written": written,
        "finalize": json.loads(fin.stdout) if fin.stdout.strip() else None,
    }
    print(json.dumps(summary))
    return 1 if failed or fin.returncode != 0 else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
