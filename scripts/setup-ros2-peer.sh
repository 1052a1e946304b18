#!/usr/bin/env bash
# Installs the third-party ROS 2 peer of the ROS 2 tests, Eclipse Cyclone DDS for Python (PyPI
# `cyclonedds`, with its C library in the wheel), into the project's cache:
#   .cache/pip-cyclonedds/
# (nothing global). crates/ros2/tests/cyclonedds_peer.py runs with it on PYTHONPATH.
# Idempotent: does nothing when the package imports.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
target="$root/.cache/pip-cyclonedds"
# Pinned with its dependencies, so that every machine tests against the same peer.
packages=(cyclonedds==11.0.1 rich-click==1.9.9 rich==15.0.0 click==8.5.1
    markdown-it-py==4.4.0 mdurl==0.1.2 pygments==2.21.0)

python="$(command -v python3 || true)"
if [ -z "$python" ]; then
    echo "setup-ros2-peer: python3 is needed to install cyclonedds" >&2
    exit 1
fi
if PYTHONPATH="$target" "$python" -c "import cyclonedds.domain" 2>/dev/null; then
    echo "ROS 2 test peer present: $target"
    exit 0
fi
echo "setup-ros2-peer: installing ${packages[0]} into $target (about 40 MB)" >&2
rm -rf "$target.partial"
"$python" -m pip install --quiet --disable-pip-version-check --no-warn-script-location --root-user-action=ignore \
    --no-deps --target "$target.partial" "${packages[@]}"
rm -rf "$target"
mv "$target.partial" "$target"
echo "ROS 2 test peer installed: $target"
