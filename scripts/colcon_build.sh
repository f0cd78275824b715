#!/usr/bin/env bash
# Build src/ as a ROS 2 workspace with colcon (colcon-core, colcon-ros, colcon-cmake,
# colcon-python-setup-py from PyPI, in .venv) into build/colcon/, --merge-install, as a full
# ROS install would: build/colcon/install/lib/<package>/<executable> for every node (what
# `ros2 run` looks for), and build/colcon/install/setup.sh for the environment.
#
#   make colcon                               # = this script (after make venv)
#   . build/colcon/install/setup.sh && build/colcon/install/lib/vbs_sim/plant
#
# The underlay is the venv (ROS 2 Jazzy from the PyPI wheels: AMENT_PREFIX_PATH and
# CMAKE_PREFIX_PATH point at it while colcon runs; the executables' shebang is the venv's
# python). Skipped while src/ is unchanged since the last build (stamp in build/colcon/).
#
# The packages' build folders are build/<package>: build/vbs_interfaces is the one
# scripts/setup_venv.sh built the venv's interfaces in (same sources, same flags), so colcon
# reconfigures it for its own install prefix (--cmake-force-configure: always, whoever
# configured it last) and finds the rosidl code compiled (a fresh clone: 5 s instead of
# ~55 s compiling it a second time). make runs -j<cores> without a load limit (colcon's
# default -l<cores> leaves a core idle on a busy machine).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
venv="$root/.venv"
out="$root/build/colcon"
stamp="$out/.stamp"

inputs_hash() {
  { find src scripts/colcon_build.sh -type f -not -path '*/__pycache__/*' \
        -not -path '*.egg-info/*' -not -path '*/build/*' -not -name '*.pyc' | sort \
        | xargs sha256sum; "$venv/bin/python" --version; } | sha256sum | cut -d' ' -f1
}

[ -x "$venv/bin/colcon" ] || { echo "[colcon] no $venv/bin/colcon: run make venv" >&2; exit 1; }
hash=$(inputs_hash)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$hash" ] && [ -f "$out/install/setup.sh" ]; then
  echo "[colcon] $out/install is up to date with src/"
  exit 0
fi
rm -f "$stamp"
echo "[colcon] building src/ into $out (--merge-install; log: $out/log)"
t0=$(date +%s)
export AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv" MAKEFLAGS="-j$(nproc)"
# colcon warns that the venv prefix has no local_setup.* (it is not a colcon workspace)
"$venv/bin/colcon" --log-base "$out/log" build --base-paths src \
    --build-base "$root/build" --install-base "$out/install" --merge-install \
    --cmake-force-configure --event-handlers console_direct- \
    --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$venv/bin/python" \
    2> >(grep -v "doesn't contain any 'local_setup" >&2)
echo "$hash" > "$stamp"
echo "[colcon] built in $(( $(date +%s) - t0 )) s: . $out/install/setup.sh"
