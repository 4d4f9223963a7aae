"""Fixtures of the trocar Python tests: the source and build trees, and one real recording."""

import os
import pathlib
import subprocess

import pytest

SOURCE = pathlib.Path(os.environ.get("TROCAR_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
BUILD = pathlib.Path(os.environ.get("TROCAR_BUILD_DIR", SOURCE / "build"))


@pytest.fixture(scope="session")
def source():
    return SOURCE


@pytest.fixture(scope="session")
def build():
    return BUILD


@pytest.fixture(scope="session")
def recording(tmp_path_factory):
    """A recording of the whole system (trocar demo: lcm-logger and every service as its own
    process) on a short scenario: approach, one 2 s insertion run, return."""
    out = BUILD / "tests" / "python_demo"
    scenario = tmp_path_factory.mktemp("scenario") / "short.yaml"
    lines = []
    for line in (SOURCE / "config/scenarios/report.yaml").read_text().splitlines():
        if line.startswith("arm:"):
            line = f"arm: {SOURCE}/config/arms/lab_arm.yaml"
        lines.append(line)
        if line.startswith("runs:"):
            break
    lines += ["  - {v_u: [1, 0, 0, 0], duration: 2}", "steps: [approach, {run: 0}, return]"]
    scenario.write_text("\n".join(lines) + "\n")
    for old in out.glob("trocar-demo-*.lcm*"):
        old.unlink()
    run = subprocess.run([str(BUILD / "bin/trocar"), "demo", "--scenario", str(scenario), "--out", str(out),
                          "--no-plots", "--no-realtime"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    found = sorted(out.glob("trocar-demo-*.lcm"))
    assert found, f"no recording in {out}:\n{run.stdout}"
    return found[-1]
