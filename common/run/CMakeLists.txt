# trocar::run — what a run of the RCM law shows: the one kinematic rollout (rcm_rollout.hpp), the one
# accumulator of a run's figures (run_figures.hpp) and summary.json (run_summary.hpp). Used by
# `trocar demo` (kinematic and system), its observer, `trocar log reanalyze` and the approach planner.
add_library(trocar_run src/rcm_rollout.cpp src/run_figures.cpp src/run_summary.cpp)
add_library(trocar::run ALIAS trocar_run)
target_include_directories(trocar_run PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_features(trocar_run PUBLIC cxx_std_20)
target_link_libraries(trocar_run PUBLIC trocar::kinematics trocar::distance trocar::rcm trocar::model
                      PRIVATE nlohmann_json::nlohmann_json)
trocar_set_warnings(trocar_run)
