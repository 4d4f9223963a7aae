#!/usr/bin/env python3
"""Speed of trocar.read_log() against the two other ways to get a recording into Python.

- trocar log export (CSV, C++) followed by numpy.loadtxt of each CSV: what a user of the CLI does;
- lcm-gen's Python classes (generated here from lcmtypes/*.lcm) decoding every event, rows kept as
  Python lists: what a user without trocar's reader writes.
Each is run `--repeat` times; the figure is the best (least disturbed) run. The outputs are checked
against each other: the same channels and rows, and the joint positions equal.
Prints one JSON object (seconds, events per second and ratios).
"""

import argparse
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

import trocar


def best_of(repeat, fn):
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def via_export(trocar_bin, recording, work):
    out = pathlib.Path(work) / "csv"
    shutil.rmtree(out, ignore_errors=True)
    subprocess.run([trocar_bin, "log", "export", str(recording), "--out", str(out), "--quiet"], check=True)
    with open(out / "TROCAR_JOINT_STATE.csv") as f:
        header = f.readline().strip().split(",")
    cols = [i for i, name in enumerate(header) if name.startswith("positions_")]
    return np.loadtxt(out / "TROCAR_JOINT_STATE.csv", delimiter=",", skiprows=1, usecols=cols)


# lcm-gen's Python package is called trocar too, so it runs in a process of its own where
# `import trocar.auth_t` finds the generated classes; it writes the joint positions for the check.
LCM_PYTHON_READER = r"""
import json, struct, sys, time
import numpy as np
import importlib
recording, out, repeat = sys.argv[1], sys.argv[2], int(sys.argv[3])
classes = {}
import trocar as pkg, pkgutil
for info in pkgutil.iter_modules(pkg.__path__):
    cls = getattr(importlib.import_module("trocar." + info.name), info.name)
    classes[cls._get_packed_fingerprint()] = cls

def read():
    rows = {}
    with open(recording, "rb") as f:
        data = f.read()
    pos, n = 0, len(data)
    while pos + 28 <= n:
        sync, _, utime, clen, dlen = struct.unpack_from(">IqqII", data, pos)
        if sync != 0xEDA1DA01:
            break
        channel = data[pos + 28:pos + 28 + clen].decode()
        payload = data[pos + 28 + clen:pos + 28 + clen + dlen]
        pos += 28 + clen + dlen
        cls = classes.get(payload[:8])
        if cls is not None:
            rows.setdefault(channel, []).append((utime, cls.decode(payload)))
    return rows

best = float("inf")
for _ in range(repeat):
    t = time.perf_counter()
    rows = read()
    best = min(best, time.perf_counter() - t)
np.save(out, np.array([m.positions for _, m in rows["TROCAR_JOINT_STATE"]]))
print(json.dumps({"seconds": best, "rows": {c: len(r) for c, r in rows.items()}}))
"""


def via_lcm_python(source, recording, work, repeat):
    gen = pathlib.Path(work) / "lcmpy"
    gen.mkdir(exist_ok=True)
    lcm_files = sorted(str(p) for p in (source / "lcmtypes").glob("*.lcm"))
    subprocess.run(["lcm-gen", "-p", "--ppath", str(gen)] + lcm_files, check=True, capture_output=True)
    out = pathlib.Path(work) / "lcm_positions.npy"
    env = dict(os.environ, PYTHONPATH=str(gen))
    run = subprocess.run([sys.executable, "-c", LCM_PYTHON_READER, str(recording), str(out), str(repeat)],
                         capture_output=True, text=True, env=env, cwd=work)  # not a folder holding our trocar
    if run.returncode != 0:
        sys.exit(f"read_log_bench: the lcm-gen Python reader failed:\n{run.stderr}")
    result = json.loads(run.stdout)
    return result["seconds"], result["rows"], np.load(out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=pathlib.Path)
    parser.add_argument("--trocar", default=str(pathlib.Path(os.environ.get("TROCAR_BUILD_DIR", "build")) / "bin/trocar"))
    parser.add_argument("--source", type=pathlib.Path, default=pathlib.Path(__file__).resolve().parents[2])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as work:
        t_read, log = best_of(args.repeat, lambda: trocar.read_log(args.recording))
        t_export, exported = best_of(args.repeat, lambda: via_export(args.trocar, args.recording, work))
        t_lcm, rows, lcm_positions = (via_lcm_python(args.source, args.recording, work, args.repeat)
                                      if shutil.which("lcm-gen") else (None, None, None))

    positions = log["TROCAR_JOINT_STATE"]["positions"]
    checks = {"export_positions_equal": bool(np.array_equal(positions, exported.reshape(positions.shape)))}
    if rows is not None:
        checks["lcm_python_positions_equal"] = bool(np.array_equal(positions, lcm_positions))
        checks["lcm_python_rows_equal"] = all(rows.get(c, 0) == ch.rows for c, ch in log.items())
    events = log.summary["events"]
    figures = {
        "recording_bytes": args.recording.stat().st_size,
        "events": events,
        "read_log_s": t_read,
        "read_log_events_per_s": events / t_read,
        "export_csv_then_loadtxt_s": t_export,
        "ratio_export_over_read_log": t_export / t_read,
    }
    if t_lcm is not None:
        figures["lcm_python_decode_s"] = t_lcm
        figures["ratio_lcm_python_over_read_log"] = t_lcm / t_read
    print(json.dumps({"python_read_log": figures, "checks": checks}, indent=2))
    if not all(checks.values()):
        print("read_log_bench: the readers disagree: " + ", ".join(k for k, v in checks.items() if not v), file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
