"""The sot_sim node publishing a physics motion (``physics:=nominal``) over real DDS."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from test_sot_sim_node import LISTENER

DURATION_S = 0.5
SAMPLES = 101


def test_a_physics_motion_reaches_a_subscriber(tmp_path: Path, ros_env: dict) -> None:
    """With ``physics:=nominal`` the node publishes the motion tracked in MuJoCo: every sample with 32 joints
    (positions and velocities), a base pose per sample, the ground truth; it logs the tracking RMS."""
    script = tmp_path / "listener.py"
    script.write_text(LISTENER)
    listener = subprocess.Popen([sys.executable, str(script), str(SAMPLES), "25"], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert listener.stdout.readline().strip() == "READY"
        node = subprocess.run(
            [sys.executable, "-m", "sot_sim.nodes.sot_sim_node", "--ros-args", "-p", "scenario:=2a",
             "-p", f"duration_s:={DURATION_S}", "-p", "physics:=nominal", "-p", "real_time:=false",
             "-p", "linger_s:=2.0", "-p", "subscriber_timeout_s:=20.0", "-p", "lead_in_s:=0.0"],
            env=ros_env, capture_output=True, text=True, timeout=60)
        out, _ = listener.communicate(timeout=30)
    finally:
        listener.kill()
    assert node.returncode == 0, node.stderr
    assert "physics (nominal servos): joint tracking RMS" in node.stderr
    summary = json.loads(out.strip().splitlines()[-1])
    assert len(summary["stamps"]) == SAMPLES
    assert summary["sizes"] == [[32, 32]] and summary["bases"] == SAMPLES
    assert json.loads(summary["truth"][0])["scenario"] == "2a"


def test_unknown_servo_setting_is_one_line_error(ros_env: dict) -> None:
    """A servo setting that physics.yaml lacks is refused with one line naming it and the known ones (exit 2)."""
    done = subprocess.run([sys.executable, "-m", "sot_sim.nodes.sot_sim_node", "--ros-args", "-p", "scenario:=2a",
                           "-p", "duration_s:=0.2", "-p", "physics:=medium"],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and "no servo setting 'medium' (has: nominal, soft, stiff)" in done.stderr
