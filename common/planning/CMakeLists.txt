# trocar::planning — the approach planner (approach_planner.hpp): IK to a stand-off on the ring axis, a
# collision-free joint path to it, a straight advance to the ring centre, timed within the speed limits.
# Used by trocar-planner and by `trocar demo`.
add_library(trocar_planning src/approach_planner.cpp)
add_library(trocar::planning ALIAS trocar_planning)
target_include_directories(trocar_planning PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_features(trocar_planning PUBLIC cxx_std_20)
target_link_libraries(trocar_planning PUBLIC trocar::kinematics trocar::distance trocar::ik trocar::rcm trocar::model
                      PRIVATE trocar::run)
trocar_set_warnings(trocar_planning)
