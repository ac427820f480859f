# Tests of sims/: each part lists its tests in its own file.
include(${CMAKE_CURRENT_SOURCE_DIR}/pusht.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/mobile.cmake OPTIONAL)
