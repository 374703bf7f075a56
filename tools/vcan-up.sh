#!/usr/bin/env bash
# Create and bring up a virtual SocketCAN interface (default vcan0) for HIL-style runs:
#   tools/vcan-up.sh [NAME]
# then: can-mass <subcommand> --interface socketcan --channel vcan0
# Needs Linux with the vcan kernel module, and root (or CAP_NET_ADMIN).
# Without kernel CAN, use the loopback remote bus instead: `can-mass bus`.
set -euo pipefail
name="${1:-vcan0}"

if [ "$(uname -s)" != "Linux" ]; then
    echo "error: SocketCAN needs Linux (this is $(uname -s)); use \`can-mass bus\` instead" >&2
    exit 1
fi
if ! command -v ip >/dev/null 2>&1; then
    echo "error: the 'ip' command (iproute2) is missing; install it (apt-get install iproute2)" >&2
    exit 1
fi
if ip link show "$name" >/dev/null 2>&1; then
    ip link set up "$name"
    echo "$name exists and is up"
    exit 0
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then
    sudo="sudo"
fi
# Load the module when it is not built in; a kernel without it cannot do vcan at all.
if ! [ -d /sys/module/vcan ]; then
    if ! $sudo modprobe vcan 2>/dev/null; then
        echo "error: this kernel has no vcan module ($(uname -r)): 'modprobe vcan' failed." >&2
        echo "       Containers usually cannot load kernel modules; load it on the host," >&2
        echo "       or use the loopback remote bus: can-mass bus" >&2
        exit 1
    fi
fi
if ! $sudo ip link add dev "$name" type vcan; then
    echo "error: 'ip link add dev $name type vcan' failed (no vcan support or no permission)" >&2
    exit 1
fi
$sudo ip link set up "$name"
echo "$name is up: use --interface socketcan --channel $name"
