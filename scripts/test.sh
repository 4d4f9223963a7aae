#!/usr/bin/env bash
# The whole test suite: installs what is missing, builds, runs the tests, in three phases:
#   normal  build/       -O3, warnings as errors: builds everything, runs every ctest case.
#   asan    build-asan/  ASan + UBSan + LeakSanitizer, -O1: builds everything but the benchmarks and
#                        the Java jar, runs every ctest case but those in asan_excluded below (the
#                        fuzzer, long real-time scenarios that shorter cases repeat).
#   tsan    build-tsan/  ThreadSanitizer, -O1: builds only tsan_targets below and runs tsan_tests,
#                        the tests that run every thread trocar starts itself (tsan_sources).
# TROCAR_CI_PHASES picks phases (default "normal asan tsan"; TROCAR_CI_PHASES=normal for a quick
# run). Extra arguments go to ctest in the normal and asan phases (e.g. -R planner); the tsan
# phase runs its own list. Incremental: nothing is rebuilt or reconfigured when nothing changed.
# A sanitizer report fails its phase even when the test around it passed (a service that died of
# one in a test that never looked at its exit code): reports go to <tree>/sanitizer-reports/.
# Every phase prints what it leaves out and why; every phase runs even when an earlier one failed;
# the last lines are each phase's build and test wall times.
# TROCAR_NORMAL_DIR, TROCAR_ASAN_DIR, TROCAR_TSAN_DIR: other trees (absolute paths).
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
phases="${TROCAR_CI_PHASES:-normal asan tsan}"
phases="${phases//,/ }"

# ctest -j2 runs the unit tests two at a time; the integration tests are RUN_SERIAL (real-time
# checks), so they run alone whatever -j says.
ctest_args=(--output-on-failure -j2 --timeout 300)
# What the asan phase leaves out, each with why (printed at each run). Never a unit test: what is
# cut is a real-time scenario whose code paths shorter tests already run under ASan. The tests are
# named by regex here, not by ctest label: a label is per executable (gtest_discover_tests), and
# system_test keeps its shorter cases in the asan phase.
asan_excluded=(
  '^bridge_protocol_fuzz$'
  'bridge_protocol_fuzz: one clang++ libFuzzer binary with its own ASan and UBSan, the same in every tree (the normal phase runs it)'
  '^system_test\.SystemDemo\.TwoDemosStartedAtOnce|^trusted_bus_test\.TrustedBus\.DemoKeeps|^multihost_test\.MultiHost\.ReportScenarioRunsAcross'
  'three 35 s runs of the report scenario (system_test TwoDemosStartedAtOnce, trusted_bus_test DemoKeeps..., multihost_test ReportScenarioRunsAcross...): under ASan it runs whole in log_check_integration_test DemoRecording..., on the firmware in system_test and multihost_test, rogues in the other trusted_bus_test cases, two systems on one host in system_test RunsOnABusOfItsOwn...'
  '^faketime_test\.'
  'faketime_test: five 31 s passes, four with the wall clock of one service stepped under libfaketime, a real-time property (the normal phase runs it); the same service code on messages dated an hour away runs under ASan in bad_input_test'
  '^hands_on_system_test\.'
  'hands_on_system_test: 70 s of a real-time hands-on scenario on the whole system (the normal phase runs it); its services run under ASan in ft_sensor_test and arm_sim_tissue_test, its decisions in controller_hands_on_test, hands_on_test, scenario_runner_test and planner_test'
  '^view_test\.'
  'view_test: headless Chromium against trocar view and a replay file (the normal phase runs it); the threads and HTTP side of the view server run under ASan in view_server_test, its state in view_state_test'
  '^chaos_test\.'
  'chaos_test: 135 s of wall-clock faults judged by real-time invariants (the normal phase runs it); its kills, restarts and log checks run under ASan in writer_test, bridge_firmware_test and log_check_integration_test. Its relays (tools/chaos) run in the normal phase only'
)

# Sources that start threads (found by the grep in check_thread_sources), with the targets and
# tests that run their threads under TSan. A new one fails the tsan phase until it is listed.
tsan_sources=(
  services/planner/plan_worker.hpp         # PlanWorker: planner_test, trocar-planner processes
  tools/bench/latency_bench.cpp            # the joint-state publisher thread
  tests/integration/firmware_sim_test.cpp  # pty reader threads beside the simavr harness
  common/netft/src/simulated_netft.cpp     # SimulatedNetFt's server: netft_simulated_test, trocar-arm-sim in arm_sim_tissue_test
  tools/view/src/view_server.cpp           # trocar view's LCM, frame and HTTP threads: view_server_test
  tests/integration/view_server_test.cpp   # its publisher and HTTP client threads, the same test
)
# Listed, but not run under TSan (the tsan phase says so at each run): the chaos relays run only in
# chaos_test, a 135 s real-time campaign whose invariants the 5-15x slower TSan services would
# break; the normal phase runs it.
tsan_uncovered=(
  tools/chaos/include/trocar/chaos/datagram_relay.hpp tools/chaos/src/datagram_relay.cpp
  tools/chaos/include/trocar/chaos/serial_relay.hpp tools/chaos/src/serial_relay.cpp
)
tsan_targets=(planner_test planner_integration_test trocar_latency_bench firmware_sim_test netft_simulated_test
              arm_sim_tissue_test view_server_test)
tsan_tests='^(planner_test|planner_integration_test|firmware_sim_test|netft_simulated_test|arm_sim_tissue_test|view_server_test)\.|^trocar_latency_bench_quick$'

summary=()
failed=0
now() { date +%s; }
fmt() { printf '%dm%02ds' $(($1 / 60)) $(($1 % 60)); }
record() {  # phase build_s test_s result
  summary+=("$(printf '  %-7s build %7s   tests %7s   %s' "$1" "$(fmt "$2")" "$(fmt "$3")" "$4")")
  case "$4" in ok*) ;; *) failed=1 ;; esac
}
print_summary() {
  local total=$(($(now) - start_all))
  echo
  echo "test.sh: phases (wall time on $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg) at the end)"
  printf '%s\n' "${summary[@]}"
  echo "  total   $(fmt "$total")"
}

# The sanitizer runtimes' options, for every process the tests start (they inherit the
# environment): stop at the first report, write it to the tree's report directory.
sanitizer_env() {  # reports
  local reports=$1
  # verify_asan_link_order=0: the faketime tests preload libfaketime ahead of the ASan runtime;
  # its clock functions call on to ASan's through dlsym(RTLD_NEXT), so the order is harmless.
  echo "ASAN_OPTIONS=halt_on_error=1:detect_leaks=1:check_initialization_order=1:strict_init_order=1:verify_asan_link_order=0:log_path=$reports/asan"
  echo "UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1:log_path=$reports/ubsan"
  echo "LSAN_OPTIONS=suppressions=$root/cmake/lsan.supp:print_suppressions=0"
  local supp=""
  [ -f "$root/cmake/tsan.supp" ] && supp=":suppressions=$root/cmake/tsan.supp"
  echo "TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1:log_path=$reports/tsan$supp"
}

# Reports left by any process; prints them and fails when there is one.
check_reports() {  # phase reports
  local files
  files=$(find "$2" -type f 2>/dev/null | sort)
  [ -z "$files" ] && return 0
  echo "test.sh: $1: $(echo "$files" | wc -l) sanitizer report(s):" >&2
  local f
  for f in $files; do
    echo "----- $f" >&2
    head -n 60 "$f" >&2
  done
  return 1
}

check_thread_sources() {
  local found listed f s missing=0
  found=$(grep -rlE 'std::j?thread([^:a-zA-Z_]|$)|pthread_create|std::async' --include='*.cpp' --include='*.hpp' \
            --include='*.c' --include='*.h' --exclude-dir='build*' --exclude-dir=.git . | sed 's|^\./||' | sort)
  for f in $found; do
    listed=0
    for s in "${tsan_sources[@]}"; do [ "$f" = "$s" ] && listed=1; done
    for s in "${tsan_uncovered[@]}"; do
      if [ "$f" = "$s" ]; then
        listed=1
        echo "test.sh: tsan: not run here: the threads of $f (tsan_uncovered: chaos_test only)" >&2
      fi
    done
    if [ $listed = 0 ]; then
      echo "test.sh: tsan: $f starts a thread that no ThreadSanitizer test runs: add it, its targets and" \
           "tests to tsan_sources in scripts/test.sh" >&2
      missing=1
    fi
  done
  return $missing
}

run_phase() {  # phase sanitize tree
  local phase=$1 sanitize=$2 dir=$3 t0 t1 t2 failures=()
  local reports="$dir/sanitizer-reports"
  local build_args=() test_args=("${ctest_args[@]}")
  echo "test.sh: $phase phase (${dir#"$root"/}/)"
  case "$phase" in
    normal) test_args+=("${user_args[@]}") ;;
    asan)
      local i regex=""
      echo "test.sh: asan: not built here: the benchmarks (trocar_bench_quick) and the Java jar (spy_test)"
      for ((i = 0; i < ${#asan_excluded[@]}; i += 2)); do
        regex+="${regex:+|}${asan_excluded[i]}"
        echo "test.sh: asan: not run here: ${asan_excluded[i + 1]}"
      done
      test_args+=(-E "$regex" "${user_args[@]}")
      ;;
    tsan)
      local t
      for t in "${tsan_targets[@]}"; do build_args+=(--target "$t"); done
      test_args+=(-R "$tsan_tests")
      echo "test.sh: tsan: runs only $tsan_tests: the other tests start no thread of trocar's own" \
           "(liblcm's receive thread hands messages over under its mutex; see cmake/tsan.supp)"
      ;;
  esac
  t0=$(now)
  if ! TROCAR_STRICT=ON TROCAR_SANITIZE="$sanitize" TROCAR_BUILD_DIR="$dir" bash "$root/scripts/build.sh" \
       "${build_args[@]}"; then
    record "$phase" $(($(now) - t0)) 0 "FAILED (build)"
    return
  fi
  t1=$(now)
  if [ "$phase" = tsan ] && ! check_thread_sources; then failures+=("a thread source without TSan test"); fi
  local san_env=()
  if [ "$sanitize" != OFF ]; then
    rm -rf "$reports" && mkdir -p "$reports"
    mapfile -t san_env < <(sanitizer_env "$reports")
  fi
  if ! env "${san_env[@]}" ctest --test-dir "$dir" "${test_args[@]}"; then failures+=("tests"); fi
  if [ "$sanitize" != OFF ] && ! check_reports "$phase" "$reports"; then
    failures+=("sanitizer reports in ${reports#"$root"/}/")
  fi
  t2=$(now)
  if [ ${#failures[@]} -eq 0 ]; then
    record "$phase" $((t1 - t0)) $((t2 - t1)) ok
  else
    record "$phase" $((t1 - t0)) $((t2 - t1)) "FAILED ($(IFS=,; echo "${failures[*]}" | sed 's/,/, /g'))"
  fi
}

user_args=("$@")
start_all=$(now)
trap print_summary EXIT
for phase in $phases; do
  case "$phase" in
    normal) run_phase normal OFF "${TROCAR_NORMAL_DIR:-$root/build}" ;;
    asan) run_phase asan address "${TROCAR_ASAN_DIR:-$root/build-asan}" ;;
    tsan) run_phase tsan thread "${TROCAR_TSAN_DIR:-$root/build-tsan}" ;;
    *) echo "test.sh: unknown phase '$phase' in TROCAR_CI_PHASES (normal, asan, tsan)" >&2; record "$phase" 0 0 "FAILED (unknown)" ;;
  esac
done
exit $failed
