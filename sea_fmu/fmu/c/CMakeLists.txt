# Build the binary of a sea-fmu native FMU (FMI 2.0 or 3.0, co-simulation and/or model
# exchange) from the FMU's own sources/, for the platform CMake targets (Linux, macOS,
# Windows with MSVC or mingw-w64, ...). Every FMU ships this file as sources/CMakeLists.txt:
#
#   unzip SeaPlant.fmu -d SeaPlant
#   cmake -S SeaPlant/sources -B build -DCMAKE_BUILD_TYPE=Release
#   cmake --build build
#   # -> build/binaries/<platform>/SeaPlant.{so,dylib,dll}; with -DFMU_INSTALL=ON the
#   #    library is also copied into SeaPlant/binaries/<platform>/ (then zip the
#   #    folder again to get an FMU for that platform)
#
# (docs/cmake/CMakeLists.txt is the same recipe for -S docs/cmake -DFMU_DIR=<folder>.)
# Cross-compiling for win64 from Linux with mingw-w64:
#   cmake -S SeaPlant/sources -B build-win64 \
#         -DCMAKE_TOOLCHAIN_FILE=docs/cmake/mingw-w64-x86_64.cmake
#
# Everything the build needs comes from the FMU: the model identifier from
# modelDescription.xml (<CoSimulation> or <ModelExchange modelIdentifier=...>), the C
# files to compile from sources/buildDescription.xml (<SourceFile name=...>; FMUs
# without one: modelDescription's <SourceFiles>), the headers from sources/. The code is
# plain C99 and needs only the C library and libm.
cmake_minimum_required(VERSION 3.15)
if(NOT DEFINED PROJECT_NAME)
  project(sea_fmu_native_fmu C)
endif()

set(default_fmu_dir "")
if(EXISTS "${CMAKE_CURRENT_LIST_DIR}/../modelDescription.xml")
  get_filename_component(default_fmu_dir "${CMAKE_CURRENT_LIST_DIR}/.." ABSOLUTE)
endif()
set(FMU_DIR "${default_fmu_dir}" CACHE PATH
    "Extracted FMU folder (holds modelDescription.xml and sources/)")
option(FMU_INSTALL "Also copy the library into FMU_DIR/binaries/<platform>/" OFF)
if(NOT EXISTS "${FMU_DIR}/modelDescription.xml" OR NOT IS_DIRECTORY "${FMU_DIR}/sources")
  message(FATAL_ERROR "FMU_DIR='${FMU_DIR}' is not an extracted FMU with "
                      "modelDescription.xml and sources/ (unzip the .fmu and pass its folder)")
endif()

file(READ "${FMU_DIR}/modelDescription.xml" description)
if(NOT description MATCHES "<(CoSimulation|ModelExchange)[^>]* modelIdentifier=\"([A-Za-z0-9_]+)\"")
  message(FATAL_ERROR "${FMU_DIR}/modelDescription.xml: no modelIdentifier")
endif()
set(model "${CMAKE_MATCH_2}")
set(fmi3 OFF)
if(description MATCHES "fmiVersion=\"3")
  set(fmi3 ON)
endif()
set(sources "")
if(EXISTS "${FMU_DIR}/sources/buildDescription.xml")
  file(READ "${FMU_DIR}/sources/buildDescription.xml" build_description)
  string(REGEX MATCHALL "<SourceFile name=\"[^\"]+\"" entries "${build_description}")
  set(pattern "<SourceFile name=\"([^\"]+)\"")
elseif(description MATCHES "<SourceFiles>(.*)</SourceFiles>")
  string(REGEX MATCHALL "<File name=\"[^\"]+\"" entries "${CMAKE_MATCH_1}")
  set(pattern "<File name=\"([^\"]+)\"")
else()
  message(FATAL_ERROR "${FMU_DIR}: no sources/buildDescription.xml and no <SourceFiles> list")
endif()
foreach(entry IN LISTS entries)
  string(REGEX REPLACE "${pattern}" "\\1" file "${entry}")
  list(APPEND sources "${FMU_DIR}/sources/${file}")
endforeach()

# binaries/ folder: FMI 2.0 win64, linux64, darwin64 (32-bit hosts: win32, linux32, ...);
# FMI 3.0 the platform tuple x86_64-windows, x86_64-linux, aarch64-darwin, ...
if(CMAKE_SIZEOF_VOID_P EQUAL 8)
  set(bits 64)
else()
  set(bits 32)
endif()
if(WIN32)
  set(platform "win${bits}")
  set(os windows)
elseif(APPLE)
  set(platform "darwin${bits}")
  set(os darwin)
else()
  set(platform "linux${bits}")
  set(os linux)
endif()
if(fmi3)
  if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(aarch64|arm64|ARM64)$")
    set(platform "aarch64-${os}")
  elseif(bits EQUAL 64)
    set(platform "x86_64-${os}")
  else()
    set(platform "x86-${os}")
  endif()
endif()

add_library(${model} SHARED ${sources})
target_include_directories(${model} PRIVATE "${FMU_DIR}/sources")
set_target_properties(${model} PROPERTIES
  PREFIX ""                      # SeaPlant.so, not libSeaPlant.so (FMI naming)
  C_STANDARD 99
  C_STANDARD_REQUIRED ON
  C_EXTENSIONS OFF
  C_VISIBILITY_PRESET hidden     # export the FMI functions only (FMI2_Export)
  LIBRARY_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/binaries/${platform}"
  RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/binaries/${platform}")
if(MSVC)
  # the DLL carries its C runtime, so it needs no Visual C++ redistributable
  set_property(TARGET ${model} PROPERTY MSVC_RUNTIME_LIBRARY "MultiThreaded")
elseif(MINGW)
  target_link_options(${model} PRIVATE -static-libgcc)
endif()
if(NOT WIN32)
  find_library(MATH_LIBRARY m)
  if(MATH_LIBRARY)
    target_link_libraries(${model} PRIVATE ${MATH_LIBRARY})
  endif()
endif()

if(FMU_INSTALL)
  add_custom_command(TARGET ${model} POST_BUILD
    COMMAND ${CMAKE_COMMAND} -E make_directory "${FMU_DIR}/binaries/${platform}"
    COMMAND ${CMAKE_COMMAND} -E copy "$<TARGET_FILE:${model}>" "${FMU_DIR}/binaries/${platform}/"
    COMMENT "Copying ${model} into ${FMU_DIR}/binaries/${platform}/")
endif()
message(STATUS "FMU ${model}: ${platform} binary from ${FMU_DIR}/sources")
