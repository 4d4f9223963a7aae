# One container per trocar service, all from the image docker/Dockerfile builds (the same binaries as
# on the host, the same flags as `trocar up`). LCM multicast with ttl=0 stays on one host, so every
# container uses the host's network. Configs are mounted read-only from the checkout, so editing
# config/ changes the next `docker compose up` without a rebuild; recordings land in ./recordings on
# the host. Every service signs and checks the bus with the host's key (docs/trusted_bus.md), mounted
# read-only from TROCAR_KEY_DIR (default ~/.config/trocar; `trocar keys init` makes it).
#
#   bash scripts/docker_base.sh && docker build --network host -f docker/Dockerfile -t trocar .
#   docker-compose -f docker/compose.yaml up            # the system runs the scenario, then holds
#   docker-compose -f docker/compose.yaml run --rm planner   # run the scenario once more
#   docker-compose -f docker/compose.yaml down
#
# SCENARIO and ARM select other files under config/ (paths inside the container), e.g.
#   SCENARIO=config/scenarios/breathing.yaml docker-compose -f docker/compose.yaml up
# TROCAR_CONFIG and TROCAR_RECORDINGS name other host folders; TROCAR_ROOT is the image's root
# (the Dockerfile's TROCAR_ROOT, default /opt/trocar).
x-trocar: &trocar
  image: ${TROCAR_IMAGE:-trocar}
  network_mode: host
  init: true               # SIGTERM reaches the service, which exits cleanly
  stop_grace_period: 5s
  working_dir: ${TROCAR_ROOT:-/opt/trocar}
  volumes:
    - ${TROCAR_CONFIG:-../config}:${TROCAR_ROOT:-/opt/trocar}/config:ro
    - ${TROCAR_KEY_DIR:-~/.config/trocar}:/run/trocar:ro
  environment:
    LCM_DEFAULT_URL: ${LCM_URL:-udpm://239.255.76.67:7667?ttl=0}
    TROCAR_KEY_FILE: /run/trocar/bus.key

services:
  arm_sim:
    <<: *trocar
    command: ["trocar-arm-sim", "--arm", "${ARM:-config/arms/lab_arm.yaml}", "--initial-deg", "5,75,20,45,-30,45"]
  distance_monitor:
    <<: *trocar
    command: ["trocar-distance-monitor", "--arm", "${ARM:-config/arms/lab_arm.yaml}",
              "--scenario", "${SCENARIO:-config/scenarios/report.yaml}"]
  rcm_controller:
    <<: *trocar
    command: ["trocar-rcm-controller", "--arm", "${ARM:-config/arms/lab_arm.yaml}",
              "--scenario", "${SCENARIO:-config/scenarios/report.yaml}"]
  planner:
    <<: *trocar
    depends_on: [arm_sim, distance_monitor, rcm_controller]
    restart: "no"
    command: ["trocar-planner", "--arm", "${ARM:-config/arms/lab_arm.yaml}",
              "--scenario", "${SCENARIO:-config/scenarios/report.yaml}", "--exit-when-done"]
  recorder:
    <<: *trocar
    volumes:
      - ${TROCAR_RECORDINGS:-../recordings}:/recordings
    command: ["sh", "-c", "exec lcm-logger -q --lcm-url=\"$$LCM_DEFAULT_URL\" -i -s /recordings/trocar-%Y%m%d-%H%M%S.lcm"]
