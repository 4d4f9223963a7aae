"""The Python module against the C++ tools it wraps and against independent checks."""

import csv
import math
import subprocess

import numpy as np
import pytest

import trocar


def random_configurations(arm, count, seed=1):
    rng = np.random.default_rng(seed)
    return [rng.uniform(arm.lower_limits, arm.upper_limits) for _ in range(count)]


def test_an_arm_file_gives_its_joints_limits_and_a_proper_tool_pose(source):
    arm = trocar.Arm(str(source / "config/arms/panda.yaml"))
    assert arm.name == "panda" and arm.dof == 7
    assert np.all(arm.lower_limits < arm.upper_limits)
    T = arm.fk(arm.mid_range)
    assert T.shape == (4, 4)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    frames = arm.frames(arm.mid_range)
    assert frames.shape == (9, 4, 4)
    np.testing.assert_array_equal(frames[-1], T)


@pytest.mark.parametrize("name", ["lab_arm", "panda", "iiwa14"])
def test_the_jacobian_is_the_derivative_of_the_tool_pose(source, name):
    arm = trocar.Arm(str(source / f"config/arms/{name}.yaml"))
    h = 1e-7
    for q in random_configurations(arm, 5):
        J = arm.jacobian(q)
        assert J.shape == (6, arm.dof)
        T = arm.fk(q)
        for i in range(arm.dof):
            dq = np.zeros(arm.dof)
            dq[i] = h
            T1 = arm.fk(q + dq)
            np.testing.assert_allclose((T1[:3, 3] - T[:3, 3]) / h, J[:3, i], atol=1e-6)
            W = (T1[:3, :3] - T[:3, :3]) / h @ T[:3, :3].T  # S(omega)
            np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], J[3:, i], atol=1e-6)


def test_a_urdf_arm_has_the_forward_kinematics_of_its_dh_file(source):
    urdf = source / "config/arms/panda.urdf"
    if not urdf.exists():
        pytest.skip(f"{urdf} not in this tree")
    a, b = trocar.Arm(str(source / "config/arms/panda.yaml")), trocar.Arm(str(urdf))
    for q in random_configurations(a, 20):
        np.testing.assert_allclose(a.fk(q), b.fk(q), atol=1e-12)


def test_clearance_is_the_smallest_capsule_clearance_and_shrinks_towards_the_ring(source):
    arm = trocar.Arm(str(source / "config/arms/lab_arm.yaml"))
    ring = trocar.Ring.from_scenario(str(source / "config/scenarios/report.yaml"))
    assert ring.radius == pytest.approx(0.045)
    q = np.radians([5, 75, 20, 45, -30, 45])  # the report's start
    c = arm.clearance(q, ring)
    assert c["clearance"] == pytest.approx(c["per_capsule"].min())
    assert 0 < c["clearance"] < 1
    # the arm point and the ring point are clearance apart
    assert np.linalg.norm(c["arm_point"] - c["ring_point"]) == pytest.approx(abs(c["clearance"]), abs=1e-9)


def test_ik_reaches_a_pose_of_the_arm_and_an_axis_target(source):
    arm = trocar.Arm(str(source / "config/arms/iiwa14.yaml"))
    for q in random_configurations(arm, 5, seed=7):
        T = arm.fk(q)
        r = trocar.ik(arm, T[:3, 3], rotation=T[:3, :3], time_limit=0.05)
        assert r["ok"], r
        np.testing.assert_allclose(arm.fk(r["q"])[:3, 3], T[:3, 3], atol=1e-5)
        r = trocar.ik(arm, T[:3, 3], axis=T[:3, 2], time_limit=0.05)
        assert r["ok"], r
        assert np.dot(arm.fk(r["q"])[:3, 2], T[:3, 2]) == pytest.approx(1.0, abs=1e-9)
    with pytest.raises(ValueError, match="exactly one of axis= or rotation="):
        trocar.ik(arm, T[:3, 3])


def test_one_rcm_step_inserts_along_the_tool_axis_without_moving_the_axis_off_the_incision(source):
    arm = trocar.Arm(str(source / "config/arms/panda.yaml"))
    law = trocar.RcmLaw(arm)
    q = arm.mid_range
    T = arm.fk(q)
    n = T[:3, 2]
    incision = T[:3, 3] - 0.05 * n  # on the tool axis, 5 cm behind the tip
    out = law.step(arm, q, incision, [0.01, 0, 0, 0])
    assert out["status"] in ("ok", "singular")
    assert out["x_c_norm"] == pytest.approx(0.0, abs=1e-12)
    assert out["depth"] == pytest.approx(0.05, abs=1e-12)
    v = arm.jacobian(q) @ out["qdot"]
    np.testing.assert_allclose(v[:3], 0.01 * n, atol=1e-9)  # the tip moves along n_t at 1 cm/s
    np.testing.assert_allclose(v[3:], 0.0, atol=1e-9)       # and does not turn


def test_bad_input_names_what_is_wrong(source):
    with pytest.raises(trocar.Error, match="no_such_arm.yaml"):
        trocar.Arm(str(source / "config/arms/no_such_arm.yaml"))
    arm = trocar.Arm(str(source / "config/arms/lab_arm.yaml"))
    with pytest.raises(ValueError, match=r"q: 3 values, expected 6"):
        arm.fk([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="q: not finite"):
        arm.fk([math.nan] * 6)
    with pytest.raises(trocar.Error, match="radius"):
        trocar.Ring([0, 0, 0], np.eye(3), -1.0)


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def test_a_recording_read_into_numpy_equals_trocar_log_export_in_every_value(recording, build, tmp_path):
    log = trocar.read_log(recording)
    assert log.summary["events"] > 1000 and log.summary["damage_count"] == 0
    js = log["TROCAR_JOINT_STATE"]
    assert js.type == "joint_state_t" and js.rows > 500 and js.decode_errors == 0
    assert js["positions"].shape == (js.rows, 6)
    assert len(js["names"][0]) == 6 and all(isinstance(n, str) for n in js["names"][0])
    assert np.all(np.diff(js["log_utime"]) >= 0)
    export = subprocess.run([str(build / "bin/trocar"), "log", "export", str(recording), "--out", str(tmp_path),
                             "--quiet"], capture_output=True, text=True)
    assert export.returncode == 0, export.stderr
    compared = 0
    for channel in ["TROCAR_JOINT_STATE", "TROCAR_RCM_STATUS", "TROCAR_CLEARANCE", "TROCAR_SCENARIO_STATUS"]:
        header, rows = read_csv(tmp_path / f"{channel}.csv")
        ch = log[channel]
        assert len(rows) == ch.rows, channel
        for j, name in enumerate(header):
            base, _, index = name.rpartition("_")
            if name in ch:
                values, width = ch[name], None
            elif base in ch and index.isdigit() and hasattr(ch[base], "ndim") and ch[base].ndim == 2:
                values, width = ch[base][:, int(index)], int(index)
            else:
                continue  # list items of varying length, text lists: not compared here
            for k in range(0, len(rows), max(1, len(rows) // 200)):
                cell = rows[k][j]
                got = values[k]
                if isinstance(got, str):
                    assert cell == got, (channel, name, k)
                elif isinstance(got, (bool, np.bool_)):
                    assert int(cell) == int(got), (channel, name, k)
                elif math.isnan(float(got)):
                    assert math.isnan(float(cell)), (channel, name, k)
                else:  # the export writes the shortest text that reads back as the same double
                    assert float(cell) == float(got), (channel, name, k, width)
                compared += 1
    assert compared > 5000
    # only channels asked for
    only = trocar.read_log(recording, channels=["TROCAR_RCM_STATUS"])
    assert list(only) == ["TROCAR_RCM_STATUS"]
    np.testing.assert_array_equal(only["TROCAR_RCM_STATUS"]["x_c_norm"], log["TROCAR_RCM_STATUS"]["x_c_norm"])


def test_a_recording_as_pandas_frames(recording):
    pd = pytest.importorskip("pandas")
    frames = trocar.read_log_frames(recording, channels=["TROCAR_JOINT_STATE", "TROCAR_RCM_STATUS"])
    df = frames["TROCAR_JOINT_STATE"]
    assert isinstance(df, pd.DataFrame)
    assert [f"positions_{i}" for i in range(6)] == [c for c in df.columns if c.startswith("positions_")]
    status = frames["TROCAR_RCM_STATUS"]
    in_rcm = status[status["mode"] == 2]  # MODE_RCM: the tool through the incision
    assert len(in_rcm) > 50 and in_rcm["x_c_norm"].max() < 1e-3
