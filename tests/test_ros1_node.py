"""autorl_nav_node on a real roscore: the closed loop through ROS topics drives the simulated robot to its goal,
and the node stops the robot when scans stop and on shutdown. Needs ROS 1 (Debian's ros-core, python3-rospy,
python3-sensor-msgs, python3-nav-msgs, python3-geometry-msgs; .ci/ros.sh installs them)."""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NEED = os.environ.get("AUTORL_NAV_REQUIRE_SERVICES") == "1"  # CI: a missing ROS fails instead of skipping
pytestmark = pytest.mark.slow  # a roscore and node processes


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ros_env(tmp_path_factory):
    """The environment of processes talking to a fresh roscore on a free port (stopped after the module)."""
    if shutil.which("roscore") is None:
        if NEED:
            pytest.fail("roscore not found: install ROS 1 (.ci/ros.sh)")
        pytest.skip("roscore not found (ROS 1 is not installed)")
    port, home = _free_port(), tmp_path_factory.mktemp("ros_home")
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_IP": "127.0.0.1", "ROS_HOME": str(home),
           "PYTHONUNBUFFERED": "1"}
    env.pop("ROS_HOSTNAME", None)
    core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    deadline = time.monotonic() + 60
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            if core.poll() is not None or time.monotonic() > deadline:
                core.kill()
                pytest.fail(f"roscore did not start: {core.stderr.read().decode(errors='replace')[-2000:]}")
            time.sleep(0.2)
    time.sleep(1.0)  # rosout and the parameter server come up after the master's port
    yield env
    os.killpg(core.pid, signal.SIGINT)
    try:
        core.wait(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(core.pid, signal.SIGKILL)


def test_the_node_closes_the_loop_through_ros_and_stops_the_robot(ros_env, tmp_path):
    out = tmp_path / "closed_loop.json"
    done = subprocess.run([sys.executable, "-m", "tests.ros_closed_loop", str(out)], cwd=ROOT, env=ros_env,
                          capture_output=True, text=True, timeout=400)
    assert out.exists(), f"exited {done.returncode}; stderr ends:\n{done.stderr[-3000:]}"
    seen = json.loads(out.read_text())
    assert done.returncode == 0, f"{seen}\nstderr ends:\n{done.stderr[-3000:]}"
    # the /cmd_vel messages drove the simulated robot to the goal, through a scanner of another layout
    assert seen["reached"] and not seen["collided"], seen
    assert seen["final_distance"] <= 0.3 and 30 <= seen["steps"] < 300 and seen["max_speed"] > 0.3, seen
    # scans withheld while driving: zero within 0.5 s, and only zeros after it
    assert all(seen["driving_before"]), seen
    assert seen["first_zero_after_scans_stopped"] is not None and seen["first_zero_after_scans_stopped"] <= 0.5, seen
    assert seen["all_zero_after_first"] and seen["twists_after_stop"] >= 5, seen
    # scans back: it drives again; SIGINT while driving: it exits cleanly and its last twist is zero
    assert seen["resumed"], seen
    assert seen["node_rc"] == 0 and seen["last_twist_after_shutdown"] == [0.0, 0.0], seen
    # idle, then driving to "reached"; a goal that came before the node's first scan (a loaded machine) stops it
    # with "no_scan" until the scan arrives
    statuses = seen["statuses"]
    first_drive = statuses.index("driving")
    assert statuses[0] == "idle" and set(statuses[1:first_drive]) <= {"no_scan"}, seen
    assert statuses[first_drive + 1] == "reached" and "stale_scan" in statuses, seen


def test_the_node_refuses_a_missing_policy_with_a_message(ros_env, tmp_path):
    missing = tmp_path / "no_such_policy"
    done = subprocess.run([sys.executable, "-m", "autorl_nav.deploy.ros1_node", f"_policy:={missing}",
                           "__name:=autorl_nav_bad"], cwd=ROOT, env=ros_env, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2
    assert str(missing) in done.stdout + done.stderr and "no saved policy file" in done.stdout + done.stderr
