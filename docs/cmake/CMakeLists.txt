# The CMake recipe of the sea-fmu native FMUs is sea_fmu/fmu/c/CMakeLists.txt; every FMU
# ships it as sources/CMakeLists.txt (cmake -S <extracted FMU>/sources). This file runs
# the same recipe on any extracted FMU folder:
#
#   unzip SeaPlant.fmu -d SeaPlant
#   cmake -S docs/cmake -B build -DFMU_DIR=$PWD/SeaPlant -DCMAKE_BUILD_TYPE=Release
#   cmake --build build
cmake_minimum_required(VERSION 3.15)
project(sea_fmu_native_fmu C)
include("${CMAKE_CURRENT_LIST_DIR}/../../sea_fmu/fmu/c/CMakeLists.txt")
