#!/usr/bin/env bash
# Install the AVR toolchain, the Arduino AVR core sources and libsimavr from Debian's
# packages (see ../shared/notes/uno-firmware-sim.md). Idempotent and silent when every
# package is already installed; runs `apt-get update` only when one is missing.
set -euo pipefail

packages=(gcc-avr avr-libc binutils-avr libsimavr-dev arduino-core-avr libelf-dev)

missing=()
for p in "${packages[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [ "$status" = "install ok installed" ] || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0

sudo=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "[setup_avr] need root (or sudo) to install: ${missing[*]}" >&2; exit 1; }
  sudo=(sudo)
fi

echo "[setup_avr] installing ${missing[*]}"
t0=$(date +%s)
log=$(mktemp)
export DEBIAN_FRONTEND=noninteractive
if ! { "${sudo[@]}" apt-get update -qq \
       && "${sudo[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"; } >"$log" 2>&1; then
  tail -30 "$log" >&2
  echo "[setup_avr] apt-get failed for: ${missing[*]} (log above)" >&2
  rm -f "$log"
  exit 1
fi
rm -f "$log"
echo "[setup_avr] done in $(( $(date +%s) - t0 )) s"
