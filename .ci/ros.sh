#!/usr/bin/env bash
# Install ROS 1 from Debian's packages for the ROS node's closed-loop test (tests/test_ros1_node.py starts its own
# roscore). Needs root, as CI has.
set -euo pipefail
if ! command -v roscore >/dev/null 2>&1 || ! [ -d /usr/lib/python3/dist-packages/nav_msgs ]; then
  apt-get update -qq >&2
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq ros-core python3-rospy python3-sensor-msgs \
    python3-nav-msgs python3-geometry-msgs python3-std-msgs >&2
fi
