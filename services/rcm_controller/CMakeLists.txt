# trocar::controller_core: every decision of the controller (modes, plan interpolation, ramps,
# incision bounds, the stop latch, supervision), pure: no LCM, no logging, no clock, so that
# tests/unit/controller_core_test.cpp drives it with explicit times and links no liblcm.
add_library(trocar_controller_core STATIC controller_core.cpp controller_safety.cpp controller_step.cpp)
add_library(trocar::controller_core ALIAS trocar_controller_core)
target_include_directories(trocar_controller_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_controller_core PUBLIC cxx_std_20)
target_link_libraries(trocar_controller_core PUBLIC trocar::service_core trocar::model trocar::kinematics
                      trocar::rcm)
trocar_set_warnings(trocar_controller_core)

# trocar::rcm_controller: the node (LCM in and out around the core), for the executable and for
# tests/unit/rcm_controller_test.cpp, which drives it with a manual clock and memq://.
add_library(trocar_rcm_controller_lib STATIC rcm_controller.cpp)
add_library(trocar::rcm_controller ALIAS trocar_rcm_controller_lib)
target_include_directories(trocar_rcm_controller_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_rcm_controller_lib PUBLIC cxx_std_20)
target_link_libraries(trocar_rcm_controller_lib PUBLIC trocar::controller_core trocar::service
                      PRIVATE spdlog::spdlog)
trocar_set_warnings(trocar_rcm_controller_lib)

add_executable(trocar_rcm_controller main.cpp)
set_target_properties(trocar_rcm_controller PROPERTIES OUTPUT_NAME trocar-rcm-controller)
target_compile_features(trocar_rcm_controller PRIVATE cxx_std_20)
target_link_libraries(trocar_rcm_controller PRIVATE trocar::rcm_controller CLI11::CLI11)
target_compile_definitions(trocar_rcm_controller PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
trocar_set_warnings(trocar_rcm_controller)
trocar_main_compile_options(trocar_rcm_controller)
