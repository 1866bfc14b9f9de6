cmake_minimum_required(VERSION 3.18)
project(kagami_retarget_native LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
find_package(nanobind CONFIG REQUIRED)
# Pinocchio and coal come from their PyPI wheels (cmeel), which install headers, libraries and CMake
# configs under site-packages/cmeel.prefix of the build environment
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c "import cmeel, pathlib; print(pathlib.Path(cmeel.__file__).resolve().parents[1] / 'cmeel.prefix')"
  OUTPUT_VARIABLE CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
list(APPEND CMAKE_PREFIX_PATH "${CMEEL_PREFIX}")
cmake_policy(SET CMP0167 OLD)  # pinocchio's and coal's configs look Boost up with FindBoost
find_package(pinocchio 4.1 REQUIRED)

nanobind_add_module(_cclik NB_STATIC src/cclik.cpp src/module.cpp)
target_link_libraries(_cclik PRIVATE pinocchio::pinocchio)
# at run time the same libraries come from the installed wheels: site-packages/cmeel.prefix/lib,
# two levels up from site-packages/kagami/retarget_native/
set_target_properties(_cclik PROPERTIES INSTALL_RPATH "$ORIGIN/../../cmeel.prefix/lib")
install(TARGETS _cclik LIBRARY DESTINATION kagami/retarget_native)
