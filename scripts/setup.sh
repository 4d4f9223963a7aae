#!/usr/bin/env bash
# Installs every Debian package trocar needs. Non-interactive, idempotent, quiet when nothing is missing.
# Used by the README's commands, .ci/run and docker/Dockerfile.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev libnlopt-cxx-dev libyaml-cpp-dev libcli11-dev libspdlog-dev libfmt-dev
  nlohmann-json3-dev liborocos-kdl-dev
  libsodium-dev faketime
  iproute2 nftables  # multihost_test: network namespaces (ip netns) and the documented firewall rule (nft)
  liblcm-dev liblcm-bin liblcm-java libglib2.0-dev default-jdk-headless libjchart2d-java
  googletest libgtest-dev libgmock-dev libbenchmark-dev
  gcc-avr avr-libc arduino-mk arduino-core-avr simavr libsimavr-dev libelf-dev libserialport-dev
  clang libclang-rt-14-dev
  gnuplot-nox
  default-jre xvfb xauth x11-apps netpbm  # lcm-spy needs a JRE with its X toolkit; its test: Xvfb, xwd, netpbm
  libcpp-httplib-dev chromium  # trocar view (docs/view.md): its HTTP server; its tests' headless browser
  docker.io docker-compose debootstrap  # docker_test (docs/docker.md): an engine of its own, a base image without a registry
  liburdfdom-dev  # URDF arms (docs/arm_models.md)
  libzstd-dev  # trocar log export --format mcap: zstd chunks (docs/logs.md)
  libspnav-dev  # trocar teleop --device spacemouse (docs/cli.md)
  pybind11-dev python3-numpy python3-pytest python3-pandas python3-matplotlib  # import trocar (docs/python.md)
)

# npm folders, each pinned by its package-lock.json; run before the apt check's early exit:
#   tools/view/web            trocar view's page (three.js, embedded at build time) and playwright-core
#                             (drives chromium in view_test);
#   tools/logtools/mcap_check @mcap/core and fzstd: mcap_export_test reads an export back with them.
root_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
for web in tools/view/web tools/logtools/mcap_check; do
  dir="$root_dir/$web"
  stamp="$dir/node_modules/.package-lock.json"  # npm ci writes it: up to date unless the lock is newer
  if [ -f "$stamp" ] && [ ! "$dir/package-lock.json" -nt "$stamp" ]; then continue; fi
  if command -v npm > /dev/null 2>&1; then
    echo "setup: npm ci in $web" >&2
    (cd "$dir" && npm ci --no-audit --no-fund --loglevel=error > /dev/null) ||
      echo "setup: npm ci in $web failed: the tests that need it skip" >&2
  else
    echo "setup: npm not found: $web has no node_modules, the tests that need it skip" >&2
  fi
done

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi

echo "setup: installing ${#missing[@]} missing package(s): ${missing[*]}" >&2
sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
source "$(dirname "${BASH_SOURCE[0]}")/progress.sh"
# apt's own output goes to a log (shown when it fails); its Status-Fd lines become one progress line.
apt_log="$(mktemp /tmp/trocar-setup.XXXXXX.log)"
t0=$SECONDS
echo "setup: apt-get update (log: $apt_log)" >&2
if ! $sudo apt-get update -q -o DPkg::Lock::Timeout=300 >>"$apt_log" 2>&1; then
  tail -n 20 "$apt_log" >&2
  echo "setup: apt-get update failed (the whole log: $apt_log)" >&2
  exit 1
fi
set +e
{ $sudo apt-get install -y -q -o DPkg::Lock::Timeout=300 -o APT::Status-Fd=3 --no-install-recommends "${missing[@]}" 3>&1 >>"$apt_log" 2>&1; echo "rc=$?" >>"$apt_log"; } | progress setup
set -e
if ! tail -n 1 "$apt_log" | grep -qx "rc=0"; then
  tail -n 20 "$apt_log" >&2
  echo "setup: apt-get install failed (the whole log: $apt_log)" >&2
  exit 1
fi
echo "setup: done in $((SECONDS - t0)) s" >&2
rm -f "$apt_log"
