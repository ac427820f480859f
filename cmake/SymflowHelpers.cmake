# Helpers used by every folder's CMakeLists.txt.

# symflow_library(<name> SOURCES ... [PUBLIC deps...] [PRIVATE deps...])
# A library target symflow::<name>, headers included as "<folder>/<file>.h" from the project root,
# registered for installation and the exported CMake package. Every library but `common` itself
# links symflow::common (common/: atomic file writing and other small utilities).
function(symflow_library name)
  cmake_parse_arguments(A "" "" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
  add_library(${name} ${A_SOURCES})
  add_library(symflow::${name} ALIAS ${name})
  target_include_directories(${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/symflow>)
  target_link_libraries(${name} PUBLIC ${A_PUBLIC} PRIVATE ${A_PRIVATE})
  # A project using the installed package compiles the headers as C++20, and for the instruction
  # set the libraries were built for: Eigen's alignment (16 bytes, or 64 with AVX-512) must agree
  # on both sides of the library boundary.
  target_compile_features(${name} PUBLIC cxx_std_20)
  if(SYMFLOW_NATIVE)
    target_compile_options(${name} INTERFACE $<INSTALL_INTERFACE:-march=native>)
  endif()
  if(NOT name STREQUAL "common")
    target_link_libraries(${name} PUBLIC common)
  endif()
  set_property(GLOBAL APPEND PROPERTY SYMFLOW_EXPORTED_TARGETS ${name})
endfunction()

# symflow_test(<name> SOURCES ... LIBS ... [TIMEOUT seconds] [LABELS ...] [THREADS gtest-filter])
# A GoogleTest executable whose tests CTest discovers one by one. THREADS names (as a GoogleTest
# filter, "Suite.Name:Suite.Other*") the tests that run threaded code (collection, training or
# evaluation with 2 threads): they also get the label `threads`, which the ThreadSanitizer build
# runs (`ctest -L threads`, docs/testing.md); the target `threads_tests` builds every executable
# with such tests (and those labelled `threads` directly). Sanitizer builds (SYMFLOW_SANITIZE)
# scale every timeout: x4 under ASan+UBSan, x10 under TSan.
function(symflow_test name)
  cmake_parse_arguments(A "" "TIMEOUT;THREADS" "SOURCES;LIBS;LABELS" ${ARGN})
  if(NOT A_TIMEOUT)
    set(A_TIMEOUT 300)
  endif()
  if(SYMFLOW_SANITIZE STREQUAL "thread")
    math(EXPR A_TIMEOUT "${A_TIMEOUT} * 10")
  elseif(SYMFLOW_SANITIZE)
    math(EXPR A_TIMEOUT "${A_TIMEOUT} * 4")
  endif()
  add_executable(${name} ${A_SOURCES})
  target_link_libraries(${name} PRIVATE ${A_LIBS} GTest::gtest GTest::gtest_main)
  if(A_THREADS OR "threads" IN_LIST A_LABELS)
    # The executables the target `threads_tests` builds (all that `ctest -L threads` needs).
    set_property(GLOBAL APPEND PROPERTY SYMFLOW_THREADS_TESTS ${name})
  endif()
  if(A_THREADS)
    # gtest_discover_tests cannot pass a list-valued property through, so a threaded test carries
    # one label: "threads", or "<labels>-threads" ("sims-threads"), which `ctest -L threads` and
    # `ctest -L sims` (regular expressions) both select.
    set(_threads_label ${A_LABELS} threads)
    list(JOIN _threads_label "-" _threads_label)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 TEST_FILTER "-${A_THREADS}"
      WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
      PROPERTIES TIMEOUT ${A_TIMEOUT} LABELS "${A_LABELS}")
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 TEST_FILTER "${A_THREADS}"
      WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
      PROPERTIES TIMEOUT ${A_TIMEOUT} LABELS ${_threads_label})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120
      WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
      PROPERTIES TIMEOUT ${A_TIMEOUT} LABELS "${A_LABELS}")
  endif()
endfunction()
