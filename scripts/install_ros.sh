#!/usr/bin/env bash
# Installs ROS 1 (Noetic-era, from Debian's own packages) for `cuprl ros-node` / `cuprl ros-sim` and
# their tests. Idempotent: does nothing when every package is already installed. Installs with apt-get
# only when running as root on a machine with apt; otherwise exits non-zero with the command to run.
# Debian's rospy is built for the system python3 (/usr/lib/python3/dist-packages); cuprl.ros adds that
# directory to sys.path itself (see src/cuprl/ros/_rospy.py).
set -euo pipefail
PACKAGES=(
    ros-core             # roscore, rosmaster, rosout, rostopic, roslaunch
    python3-rospy
    python3-std-msgs
    python3-geometry-msgs  # Twist, PointStamped
    python3-sensor-msgs    # Image
    python3-nav-msgs       # Odometry
)
missing=()
for p in "${PACKAGES[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$p")
    fi
done
if [ ${#missing[@]} -eq 0 ]; then
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "install_ros.sh: apt-get not found; install ROS 1 (${missing[*]}) with your system's package manager" >&2
    exit 1
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "install_ros.sh: not root; run: sudo apt-get install -y ${missing[*]}" >&2
    exit 1
fi
echo "install_ros.sh: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
if ! apt-get install -y -q -o DPkg::Lock::Timeout=120 --no-install-recommends "${missing[@]}" >/tmp/cuprl-install-ros.log 2>&1; then
    # A stale package index is the usual cause on a fresh machine: refresh once and retry.
    apt-get update -q >>/tmp/cuprl-install-ros.log 2>&1 || true
    if ! apt-get install -y -q -o DPkg::Lock::Timeout=120 --no-install-recommends "${missing[@]}" >>/tmp/cuprl-install-ros.log 2>&1; then
        echo "install_ros.sh: apt-get install failed; see /tmp/cuprl-install-ros.log" >&2
        exit 1
    fi
fi
