# trocar on Debian 12: a build stage (the project's own scripts, as the README's commands) and a runtime
# image with only the executables, the configs and the shared libraries they load.
#
#   bash scripts/docker_base.sh                      # trocar/debian:12 by debootstrap (no registry needed)
#   docker build --network host -f docker/Dockerfile -t trocar .
#   docker run --rm --network host -v ~/.config/trocar:/root/.config/trocar:ro trocar trocar demo
#
# BASE: any Debian 12 image (debian:12 where a registry is reachable). TROCAR_PREBUILT=1 takes the
# executables of the host's build/ from the context instead of compiling (the same runtime image in a
# minute; the host's tree must be a Debian 12 build); TROCAR_ROOT must then be the host's checkout path,
# because the services' default config paths are compiled in.
ARG BASE=trocar/debian:12

FROM ${BASE} AS build
ARG TROCAR_PREBUILT=0
ARG TROCAR_ROOT=/opt/trocar
WORKDIR ${TROCAR_ROOT}
COPY scripts/ scripts/
RUN if [ "$TROCAR_PREBUILT" != 1 ]; then bash scripts/setup.sh && rm -rf /var/lib/apt/lists/*; fi
COPY . .
RUN if [ "$TROCAR_PREBUILT" = 1 ]; then \
      test -x build/bin/trocar || { echo "TROCAR_PREBUILT=1: no build/bin/trocar in the context (run scripts/build.sh first)" >&2; exit 1; }; \
    else \
      rm -rf build && TROCAR_CCACHE=OFF bash scripts/build.sh --target trocar trocar_arm_sim trocar_planner \
        trocar_rcm_controller trocar_distance_monitor trocar_bridge trocar_ft_sensor; \
    fi

FROM ${BASE}
ARG TROCAR_ROOT=/opt/trocar
# The libraries the executables load (ldd build/bin/*), lcm-logger for recordings, gnuplot for plots.
RUN apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
      libcpp-httplib0.11 libfmt9 libglib2.0-0 liblcm1 liblcm-bin libnlopt0 libnlopt-cxx0 liborocos-kdl1.5 \
      libserialport0 libsodium23 libspdlog1.10 libyaml-cpp0.7 libelf1 libsimavr2 liburdfdom-model3.0 libspnav0 \
      libzstd1 gnuplot-nox \
    && rm -rf /var/lib/apt/lists/*
WORKDIR ${TROCAR_ROOT}
COPY --from=build ${TROCAR_ROOT}/build/bin/ build/bin/
COPY --from=build ${TROCAR_ROOT}/config/ config/
COPY --from=build ${TROCAR_ROOT}/services/arm_sim/*.yaml services/arm_sim/
ENV PATH=${TROCAR_ROOT}/build/bin:$PATH
CMD ["trocar", "demo"]
