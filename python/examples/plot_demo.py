#!/usr/bin/env python3
"""Plots a demo recording with matplotlib: the joint angles, the RCM error and the clearance.

    bash scripts/demo.sh                                   # writes build/demo/trocar-demo-*.lcm
    python3 python/examples/plot_demo.py build/demo/trocar-demo-<time>.lcm -o demo.png
"""

import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")  # files, no window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import trocar  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=pathlib.Path, help="lcm-logger file of a trocar run")
    parser.add_argument("-o", "--out", type=pathlib.Path, default=pathlib.Path("demo.png"), help="image to write")
    args = parser.parse_args()

    log = trocar.read_log(args.recording, channels=["TROCAR_JOINT_STATE", "TROCAR_RCM_STATUS", "TROCAR_CLEARANCE"])
    js, status, clearance = log["TROCAR_JOINT_STATE"], log["TROCAR_RCM_STATUS"], log["TROCAR_CLEARANCE"]

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    axes[0].plot(js["time_s"], np.degrees(js["positions"]))
    axes[0].set_ylabel("joint angle [deg]")
    axes[0].legend([f"q{i + 1}" for i in range(js["positions"].shape[1])], ncol=4, fontsize="small")
    in_rcm = status["mode"] >= 2  # MODE_RCM and MODE_HANDS_ON: the tool through the incision
    axes[1].semilogy(status["time_s"][in_rcm], 1e3 * status["x_c_norm"][in_rcm], ".", markersize=2)
    axes[1].set_ylabel("|x_c| in RCM [mm]")
    axes[2].plot(clearance["time_s"], 1e3 * clearance["min_clearance"])
    axes[2].set_ylabel("min clearance [mm]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{args.recording.name}: {js.rows} joint states, max |x_c| in RCM "
                 f"{1e3 * status['x_c_norm'][in_rcm].max():.3f} mm")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
