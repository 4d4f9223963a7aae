# The sanitizer variants of the build: TROCAR_SANITIZE=address (ASan + UBSan + LeakSanitizer, the
# whole suite) or thread (ThreadSanitizer, the code that starts threads). scripts/test.sh builds and
# runs both in CI, each in its own tree (build-asan/, build-tsan/). trocar_set_warnings() applies
# the flags, so every trocar target is instrumented and nothing else (Debian's libraries are not).

set(TROCAR_SANITIZE OFF CACHE STRING "Sanitizer variant: OFF, address (ASan+UBSan) or thread (TSan)")
set_property(CACHE TROCAR_SANITIZE PROPERTY STRINGS OFF address thread)
# ON was the option's only value before there were two variants: it meant ASan + UBSan.
if(TROCAR_SANITIZE MATCHES "^(ON|on|On|TRUE|true|1|YES|yes)$")
  set(TROCAR_SANITIZE address CACHE STRING "Sanitizer variant: OFF, address (ASan+UBSan) or thread (TSan)" FORCE)
endif()
if(NOT TROCAR_SANITIZE)
  set(TROCAR_SANITIZER "")
elseif(TROCAR_SANITIZE STREQUAL "address" OR TROCAR_SANITIZE STREQUAL "thread")
  set(TROCAR_SANITIZER ${TROCAR_SANITIZE})
else()
  message(FATAL_ERROR "TROCAR_SANITIZE='${TROCAR_SANITIZE}': expected OFF, address or thread")
endif()

if(TROCAR_SANITIZER STREQUAL "address")
  # vptr is off: LCM 1.3.1's own C++ subscribe trips gcc 12's vptr check (a false positive in its
  # callback cast), see services/README.md. No recovery: the first report ends the process, so a
  # report cannot scroll by in a test that still passes.
  # alignment and null are off too: on x86-64 a misaligned load is not undefined in the hardware's
  # sense and ASan reports a null dereference as a SEGV with its stack anyway, while the two checks
  # instrument every load and store through a pointer and cost about a quarter of this tree's
  # compile time (measured on these 2 cores), time CI needs for tests.
  set(TROCAR_SANITIZER_FLAGS -fsanitize=address,undefined -fno-sanitize=vptr,alignment,null
                             -fno-sanitize-recover=all -fno-omit-frame-pointer)
elseif(TROCAR_SANITIZER STREQUAL "thread")
  set(TROCAR_SANITIZER_FLAGS -fsanitize=thread)
endif()
if(TROCAR_SANITIZER)
  # -O1 with line tables (-g1): the sanitizer trees compile in about half the time of -O3 and their
  # reports still name file:line; they come after the build type's flags, so they win. gcc 12's
  # -Wmaybe-uninitialized is wrong on instrumented -O1 code (std::regex's std::function members in
  # libstdc++'s own headers): it is off here and stays an error in the normal tree.
  set(TROCAR_SANITIZER_COMPILE_FLAGS ${TROCAR_SANITIZER_FLAGS} -O1 -g1 -Wno-maybe-uninitialized)
  message(STATUS "trocar: sanitizer variant '${TROCAR_SANITIZER}' (${TROCAR_SANITIZER_COMPILE_FLAGS})")
endif()

# trocar_apply_sanitizer(<target>): the variant's compile and link flags, and the definition
# TROCAR_SANITIZED="address" or "thread" a test checks to skip what cannot run instrumented.
function(trocar_apply_sanitizer target)
  if(NOT TROCAR_SANITIZER)
    return()
  endif()
  target_compile_options(${target} PRIVATE ${TROCAR_SANITIZER_COMPILE_FLAGS})
  target_link_options(${target} PRIVATE ${TROCAR_SANITIZER_FLAGS})
  target_compile_definitions(${target} PRIVATE TROCAR_SANITIZED="${TROCAR_SANITIZER}")
endfunction()

# trocar_main_compile_options(<target>): an executable whose only source is a main.cpp (flags, checks,
# construct, run) compiles at -O0 in the sanitizer trees: its code runs once, and CLI11's and spdlog's
# templates at instrumented -O1 are most of that TU's time. What it runs lives in libraries at -O1.
function(trocar_main_compile_options target)
  if(TROCAR_SANITIZER)
    target_compile_options(${target} PRIVATE -O0)
  endif()
endfunction()
