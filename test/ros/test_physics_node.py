"""The sot_sim node publishing a physics motion (``physics:=nominal``) over real DDS."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from test_sot_sim_node import SAMPLES, listen_to_a_motion

DURATION_S = 0.5  # SAMPLES: as test_sot_sim_node's (0.5 s at 200 Hz)


def test_a_physics_motion_reaches_a_subscriber(tmp_path: Path, ros_env: dict) -> None:
    """With ``physics:=nominal`` the node publishes the motion tracked in MuJoCo: every sample with 32 joints
    (positions and velocities), a base pose per sample, the ground truth; it logs the tracking RMS."""
    log = tmp_path / "sot_sim.log"
    code, ros, _ = listen_to_a_motion(ros_env, log, [
        "-p", "scenario:=2a", "-p", f"duration_s:={DURATION_S}", "-p", "physics:=nominal", "-p", "real_time:=false",
        "-p", "linger_s:=2.0", "-p", "subscriber_timeout_s:=20.0", "-p", "lead_in_s:=0.0"])
    assert code == 0, log.read_text()[-800:]
    assert "physics (nominal servos): joint tracking RMS" in log.read_text()
    assert len(ros.stamps_ns("/joint_states")) == SAMPLES
    assert {(len(m.position), len(m.velocity)) for m in ros.messages["/joint_states"]} == {(32, 32)}
    assert len(ros.messages["/base_pose"]) == SAMPLES
    assert json.loads(ros.messages["/ground_truth"][0].data)["scenario"] == "2a"


def test_unknown_servo_setting_is_one_line_error(ros_env: dict) -> None:
    """A servo setting that physics.yaml lacks is refused with one line naming it and the known ones (exit 2)."""
    done = subprocess.run([sys.executable, "-m", "sot_sim.nodes.sot_sim_node", "--ros-args", "-p", "scenario:=2a",
                           "-p", "duration_s:=0.2", "-p", "physics:=medium"],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and "no servo setting 'medium' (has: nominal, soft, stiff)" in done.stderr
