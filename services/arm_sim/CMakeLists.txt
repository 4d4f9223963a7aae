# trocar-arm-sim: the simulated servo arm. The logic is a library (trocar::arm_sim) so that
# tests/unit/arm_sim_test.cpp can drive it with a manual clock and memq://.
# The incision wall and the wrist F/T sensor are pure (trocar::arm_sim_core, no LCM): their unit
# tests (tissue_test, force_sensor_test) link no liblcm.
add_library(trocar_arm_sim_core STATIC tissue.cpp force_sensor.cpp)
add_library(trocar::arm_sim_core ALIAS trocar_arm_sim_core)
target_include_directories(trocar_arm_sim_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_arm_sim_core PUBLIC cxx_std_20)
target_link_libraries(trocar_arm_sim_core PUBLIC trocar::service_core trocar::model PRIVATE trocar::netft)
trocar_set_warnings(trocar_arm_sim_core)

add_library(trocar_arm_sim_lib STATIC arm_sim.cpp)
add_library(trocar::arm_sim ALIAS trocar_arm_sim_lib)
target_include_directories(trocar_arm_sim_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_arm_sim_lib PUBLIC cxx_std_20)
target_link_libraries(trocar_arm_sim_lib PUBLIC trocar::arm_sim_core trocar::service trocar::model
                      trocar::kinematics trocar::netft PRIVATE spdlog::spdlog yaml-cpp)
trocar_set_warnings(trocar_arm_sim_lib)

add_executable(trocar_arm_sim main.cpp)
set_target_properties(trocar_arm_sim PROPERTIES OUTPUT_NAME trocar-arm-sim)
target_compile_features(trocar_arm_sim PRIVATE cxx_std_20)
target_link_libraries(trocar_arm_sim PRIVATE trocar::arm_sim CLI11::CLI11 spdlog::spdlog)
target_compile_definitions(trocar_arm_sim PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
trocar_set_warnings(trocar_arm_sim)
trocar_main_compile_options(trocar_arm_sim)
