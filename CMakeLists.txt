cmake_minimum_required(VERSION 3.25)
project(symflow VERSION 0.1.0 LANGUAGES C CXX)

# ---- Options ---------------------------------------------------------------
option(SYMFLOW_NATIVE "Compile with -march=native (turn off for portable binaries)" ON)
option(SYMFLOW_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SYMFLOW_BUILD_BENCH "Build the benchmarks under bench/" ON)
option(SYMFLOW_BUILD_SIMS "Build the simulated tasks (needs MuJoCo and Box2D)" ON)
option(SYMFLOW_BUILD_FUZZ "Build the libFuzzer targets under fuzz/ (clang; instruments everything)" OFF)
# MPI (Open MPI from Debian) for `mpirun symflow reproduce|train` (docs/distributed.md): AUTO uses it
# when CMake finds it, ON requires it, OFF builds the one-process program only.
set(SYMFLOW_WITH_MPI AUTO CACHE STRING "Build the MPI sweep and data-parallel training: AUTO, ON or OFF")
set_property(CACHE SYMFLOW_WITH_MPI PROPERTY STRINGS AUTO ON OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# -O3 for Release; never -ffast-math (it breaks NaN checks and GELU gradients).
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")
add_compile_options(-Wall -Wextra)
# No floating-point traps: nothing here reads or enables the FP exception flags, and with GCC's
# default -ftrapping-math a select such as `x == x ? y : x` counts as control flow that may trap,
# so no loop over the float activations of autodiff/act_math.h vectorised (GCC 12: SiLU, both
# GELUs, Mish, exp, tanh, erf all scalar). The values are unchanged: this allows if-conversion,
# not reassociation or contraction (Clang's default already).
add_compile_options(-fno-trapping-math)
# Nothing reads errno after a math function, and with it std::sqrt is a call (to set EDOM for a
# negative argument) that no loop vectorises around.
add_compile_options(-fno-math-errno)
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  # Clang reports every `#pragma omp simd` loop it leaves scalar (under the sanitizers, all of
  # ops_attention.cc's): a missed optimisation, not a defect of the code.
  add_compile_options(-Wno-pass-failed)
endif()
if(SYMFLOW_NATIVE)
  add_compile_options(-march=native)
endif()
# Sanitizer builds (docs/testing.md): "address,undefined" (GCC or Clang) or "thread" (Clang with
# LLVM's libomp, whose Archer tool tells ThreadSanitizer about OpenMP's synchronisation).
set(SYMFLOW_SANITIZE "" CACHE STRING
    "Sanitizers to build with: empty (none), \"address,undefined\" or \"thread\"")
set_property(CACHE SYMFLOW_SANITIZE PROPERTY STRINGS "" "address,undefined" "thread")
if(SYMFLOW_SANITIZE)
  if(NOT SYMFLOW_SANITIZE MATCHES "^(address,undefined|address|undefined|thread)$")
    message(FATAL_ERROR "symflow: SYMFLOW_SANITIZE='${SYMFLOW_SANITIZE}' is not one of "
                        "\"\", \"address,undefined\", \"thread\"")
  endif()
  if(SYMFLOW_SANITIZE STREQUAL "thread" AND NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    # GCC's libgomp is not instrumented: its barriers are invisible to ThreadSanitizer, which then
    # reports every OpenMP loop as a race.
    message(FATAL_ERROR "symflow: SYMFLOW_SANITIZE=thread needs Clang and LLVM's libomp "
                        "(CC=clang CXX=clang++, package libomp-14-dev); see docs/testing.md")
  endif()
  # -g1: line tables, so that every report names file:line.
  add_compile_options(-fsanitize=${SYMFLOW_SANITIZE} -fno-omit-frame-pointer -g1)
  add_link_options(-fsanitize=${SYMFLOW_SANITIZE})
  if(SYMFLOW_SANITIZE MATCHES "undefined")
    # Undefined behaviour aborts the process (and fails its test) instead of printing and going on.
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
endif()

if(SYMFLOW_BUILD_FUZZ)
  include(fuzz/instrument.cmake)  # ASan + UBSan + coverage on every target (docs/fuzzing.md)
endif()

include(GNUInstallDirs)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)

# ---- Dependencies (all from Debian 12 packages; scripts/install_deps.sh) ----
find_package(OpenMP REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
set(SYMFLOW_HAVE_MPI OFF)
if(SYMFLOW_WITH_MPI STREQUAL "ON")
  find_package(MPI 3.0 REQUIRED COMPONENTS C)
  set(SYMFLOW_HAVE_MPI ON)
elseif(SYMFLOW_WITH_MPI STREQUAL "AUTO")
  find_package(MPI 3.0 COMPONENTS C)
  set(SYMFLOW_HAVE_MPI ${MPI_C_FOUND})
elseif(NOT SYMFLOW_WITH_MPI STREQUAL "OFF")
  message(FATAL_ERROR "symflow: SYMFLOW_WITH_MPI='${SYMFLOW_WITH_MPI}' is not AUTO, ON or OFF")
endif()
message(STATUS "symflow: MPI ${SYMFLOW_HAVE_MPI} (SYMFLOW_WITH_MPI=${SYMFLOW_WITH_MPI})")
include(SymflowHelpers)
include(SymflowDeps)   # oneDNN, SuiteSparse/SPQR, MuJoCo, Box2D, cairo, giflib, HDF5: imported targets

# ---- Libraries, one per folder ----------------------------------------------
foreach(dir common autodiff nn equivariance flowmatch sims experiments)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()

if(SYMFLOW_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
  # `cmake --build <dir> --target threads_tests`: only what `ctest -L threads` runs (the TSan job).
  get_property(_threads_tests GLOBAL PROPERTY SYMFLOW_THREADS_TESTS)
  add_custom_target(threads_tests)
  if(_threads_tests)
    add_dependencies(threads_tests ${_threads_tests})
  endif()
endif()
if(SYMFLOW_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()
if(SYMFLOW_BUILD_BENCH AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()

# ---- Install + exported CMake package: find_package(symflow) ---------------
include(CMakePackageConfigHelpers)
get_property(SYMFLOW_EXPORTED_TARGETS GLOBAL PROPERTY SYMFLOW_EXPORTED_TARGETS)
if(SYMFLOW_EXPORTED_TARGETS)
  install(TARGETS ${SYMFLOW_EXPORTED_TARGETS} EXPORT symflowTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
          RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
          INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(EXPORT symflowTargets NAMESPACE symflow::
          DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/symflow)
endif()
foreach(dir common autodiff nn equivariance flowmatch sims)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir})
    install(DIRECTORY ${dir}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/symflow/${dir}
            FILES_MATCHING PATTERN "*.h")
  endif()
endforeach()
install(FILES cmake/SymflowDeps.cmake DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/symflow)
configure_package_config_file(cmake/symflowConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/symflowConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/symflow)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/symflowConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/symflowConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/symflowConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/symflow)
