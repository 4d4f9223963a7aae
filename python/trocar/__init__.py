"""trocar: software Remote Center of Motion control, from Python.

The C++ core of trocar through pybind11, in SI units (m, rad, s) as everywhere in trocar:

    import numpy as np, trocar
    arm = trocar.Arm("config/arms/panda.yaml")        # or a .urdf
    T = arm.fk(arm.mid_range)                          # 4x4 tool-tip pose
    J = arm.jacobian(arm.mid_range)                    # 6 x n
    ring = trocar.Ring.from_scenario("config/scenarios/report.yaml")
    arm.clearance(q, ring)["clearance"]                # m
    trocar.ik(arm, position, axis=axis)["q"]
    trocar.RcmLaw(arm).step(arm, q, incision_point, v_u)["qdot"]
    log = trocar.read_log("build/demo/trocar-demo-....lcm")
    js = log["TROCAR_JOINT_STATE"]                     # dict of numpy columns
    df = trocar.read_log_frames(path)["TROCAR_RCM_STATUS"]   # pandas, where installed
"""

from ._trocar import Arm, Error, Ring, RcmLaw, ik  # noqa: F401
from . import _trocar

__all__ = ["Arm", "Error", "Ring", "RcmLaw", "ik", "read_log", "read_log_frames", "Channel"]


class Channel(dict):
    """One channel of a recording: a dict of numpy columns with .type, .rows and .decode_errors."""

    def __init__(self, columns, meta):
        super().__init__(columns)
        self.type = meta["type"]
        self.rows = meta["rows"]
        self.decode_errors = meta["decode_errors"]

    def __repr__(self):
        return f"<trocar.Channel {self.type}: {self.rows} rows, columns {list(self)}>"


class Log(dict):
    """A recording read by read_log(): channel name -> Channel, and .summary (events, unknown, damage)."""

    def __init__(self, raw):
        super().__init__({name: Channel(*table) for name, table in raw["channels"].items()})
        self.summary = raw["summary"]


def read_log(path, channels=None):
    """Reads an lcm-logger recording into numpy columns, one Channel per LCM channel.

    Every field of the message type is a column, named as in lcmtypes/*.lcm (auth_writer and
    auth_counter for the auth block), plus time_s (since the first event) and log_utime [us].
    Scalars are 1-D arrays, fixed arrays and same-length lists are 2-D (rows x width), strings
    are lists. channels: an iterable of names to keep (default: all).
    """
    return Log(_trocar.read_log(str(path), list(channels or [])))


def read_log_frames(path, channels=None):
    """As read_log(), each channel as a pandas DataFrame; 2-D columns become name_0, name_1, ..."""
    import pandas as pd  # optional: only this function needs it

    frames = {}
    for name, ch in read_log(path, channels).items():
        cols = {}
        for key, value in ch.items():
            if hasattr(value, "ndim") and value.ndim == 2:
                for i in range(value.shape[1]):
                    cols[f"{key}_{i}"] = value[:, i]
            else:
                cols[key] = value
        frames[name] = pd.DataFrame(cols)
    return frames
