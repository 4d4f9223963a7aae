#!/usr/bin/env bash
# docker_test: the runtime image of docker/Dockerfile (TROCAR_PREBUILT=1: this tree's executables) on
# a Debian 12 base made by scripts/docker_base.sh, `trocar demo` in a container, and the services of
# docker/compose.yaml running a short scenario to its end. A private Docker daemon of its own (socket,
# exec root and pid file in a temporary folder, images kept in the build tree so a second run is
# fast) never touches a daemon of the machine's. Exit 77 (ctest: skipped) where no engine can start.
#   docker_test.sh SOURCE_DIR BUILD_DIR
set -uo pipefail
root=$1 build=$2
skip() { echo "docker_test: SKIPPED: $*"; exit 77; }
fail() { echo "docker_test: FAILED: $*"; exit 1; }
for tool in dockerd docker docker-compose debootstrap; do
  command -v "$tool" > /dev/null || skip "$tool not found (Debian packages docker.io docker-compose debootstrap; scripts/setup.sh installs them)"
done
[ "$(id -u)" = 0 ] || skip "dockerd needs root"
[ -x "$build/bin/trocar" ] || fail "no $build/bin/trocar: build the tree first"

run=$(mktemp -d /tmp/trocar-docker.XXXXXX)
data="$build/tests/docker-data"
mkdir -p "$data" "$run/exec" "$run/key" "$run/out" "$run/rec"
export DOCKER_HOST="unix://$run/docker.sock"
cleanup() {
  docker-compose -p "trocar_docker_test_$$" -f "$root/docker/compose.yaml" down --timeout 5 > /dev/null 2>&1
  if [ -f "$run/docker.pid" ]; then
    kill "$(cat "$run/docker.pid")" 2> /dev/null
    for _ in $(seq 100); do [ -f "$run/docker.pid" ] || break; sleep 0.2; done
  fi
  # The daemon's network namespace stays mounted in its exec root.
  awk -v w="$run/" 'index($2, w) == 1 {print $2}' /proc/mounts | sort -r | xargs -r -n 1 umount -l 2> /dev/null
  rm -rf --one-file-system "$run"
}
trap cleanup EXIT
step() { echo "docker_test: $1: $2 s"; }

# The daemon: no iptables, no bridge (these machines allow neither); every container on the host's network.
t=$SECONDS
dockerd --iptables=false --bridge=none --data-root "$data" --exec-root "$run/exec" --pidfile "$run/docker.pid" \
        -H "$DOCKER_HOST" > "$run/dockerd.log" 2>&1 &
for _ in $(seq 150); do docker version > /dev/null 2>&1 && break; sleep 0.2; done
if ! docker version > /dev/null 2>&1; then
  tail -n 15 "$run/dockerd.log"
  skip "dockerd did not start within 30 s (its log above)"
fi
step "daemon start" $((SECONDS - t))

t=$SECONDS
bash "$root/scripts/docker_base.sh" || fail "scripts/docker_base.sh"
step "base image trocar/debian:12 (debootstrap + import, or kept from an earlier run)" $((SECONDS - t))

t=$SECONDS
image="trocar:docker-test"
if ! docker build --network host -f "$root/docker/Dockerfile" --build-arg TROCAR_PREBUILT=1 \
       --build-arg TROCAR_ROOT="$root" -t "$image" "$root" > "$run/build.log" 2>&1; then
  tail -n 30 "$run/build.log"
  fail "docker build"
fi
step "docker build (runtime image of this tree's executables)" $((SECONDS - t))
echo "docker_test: image $image: $(docker image inspect -f '{{.Size}}' "$image" | awk '{printf "%.0f MB", $1 / 1e6}')"

# A short scenario (approach, one 2 s run, return) in a copy of config/, mounted over the image's.
cp -r "$root/config" "$run/config"
awk '{print} /^runs:/ {exit}' "$root/config/scenarios/report.yaml" > "$run/config/scenarios/short.yaml"
printf '  - {v_u: [1, 0, 0, 0], duration: 2}\nsteps: [approach, {run: 0}, return]\n' >> "$run/config/scenarios/short.yaml"
"$build/bin/trocar" keys init --key-file "$run/key/bus.key" > /dev/null || fail "trocar keys init"
mounts=(-v "$run/key:/run/trocar:ro" -e TROCAR_KEY_FILE=/run/trocar/bus.key -v "$run/config:$root/config:ro")

t=$SECONDS
if ! docker run --rm --network host "${mounts[@]}" -v "$run/out:/out" "$image" \
       trocar demo --scenario config/scenarios/short.yaml --out /out --no-realtime > "$run/demo.log" 2>&1; then
  tail -n 30 "$run/demo.log"
  fail "trocar demo in a container"
fi
grep -q "done (all 3 steps done)" "$run/demo.log" || { tail -n 30 "$run/demo.log"; fail "the demo's scenario did not end done"; }
grep -q "^log check: pass" "$run/demo.log" || { tail -n 30 "$run/demo.log"; fail "the demo's log check did not pass"; }
[ -s "$run/out/summary.json" ] || fail "no summary.json from the demo in the container"
step "trocar demo in a container (short scenario)" $((SECONDS - t))

# The services of compose.yaml, one container each, on a bus of this test's own; the planner's end ends them.
t=$SECONDS
port=$((20000 + $$ % 20000))
if ! TROCAR_IMAGE="$image" TROCAR_ROOT="$root" TROCAR_CONFIG="$run/config" TROCAR_KEY_DIR="$run/key" \
     TROCAR_RECORDINGS="$run/rec" SCENARIO=config/scenarios/short.yaml LCM_URL="udpm://239.255.76.67:$port?ttl=0" \
     docker-compose -p "trocar_docker_test_$$" -f "$root/docker/compose.yaml" up --exit-code-from planner \
     > "$run/compose.log" 2>&1; then
  tail -n 40 "$run/compose.log"
  fail "docker-compose up: the planner did not exit 0"
fi
grep -q "scenario 'report' done: all 3 steps done" "$run/compose.log" || { tail -n 40 "$run/compose.log"; fail "compose: scenario not done"; }
recording=$(ls "$run/rec"/trocar-*.lcm* 2> /dev/null | head -n 1)
[ -n "$recording" ] || fail "compose: the recorder container wrote no recording"
TROCAR_KEY_FILE="$run/key/bus.key" "$build/bin/trocar" log info "$recording" > "$run/info.log" 2>&1 ||
  { cat "$run/info.log"; fail "trocar log info on the compose recording"; }
grep -q "TROCAR_JOINT_STATE" "$run/info.log" || { cat "$run/info.log"; fail "the compose recording has no joint states"; }
step "docker-compose up: 5 services, the short scenario to its end" $((SECONDS - t))
echo "docker_test: passed"
