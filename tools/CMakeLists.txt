add_subdirectory(launch)
add_subdirectory(trocar)
if(TROCAR_BUILD_BENCHMARKS)
  add_subdirectory(bench)
  # trocar-latency-bench starts its processes with the launch helper.
  if(TARGET trocar_latency_bench)
    target_link_libraries(trocar_latency_bench PRIVATE trocar::launch_process)
  endif()
endif()
