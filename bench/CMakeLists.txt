# Benchmarks: never part of the test pass/fail. Each part lists its programs in its own file.
foreach(part autodiff nn equivariance flowmatch sims)
  include(${CMAKE_CURRENT_SOURCE_DIR}/${part}.cmake OPTIONAL)
endforeach()
include(${CMAKE_CURRENT_SOURCE_DIR}/mobile.cmake OPTIONAL)
