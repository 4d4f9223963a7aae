add_library(trocar_model src/arm_model.cpp src/config_value.cpp src/scenario.cpp src/decompositions.cpp src/types.cpp src/urdf_model.cpp)
add_library(trocar::model ALIAS trocar_model)
target_include_directories(trocar_model PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_features(trocar_model PUBLIC cxx_std_20)
target_link_libraries(trocar_model PUBLIC Eigen3::Eigen PRIVATE yaml-cpp)
# URDF arms (src/urdf_model.cpp): urdfdom parses; its target brings console_bridge and TinyXML, which
# checks the tree first.
find_package(urdfdom REQUIRED)
target_link_libraries(trocar_model PRIVATE urdfdom::urdfdom_model)
trocar_set_warnings(trocar_model)
