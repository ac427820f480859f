# Benchmarks of equivariance/ (plain timed programs): commutant solve times for large
# representations, and the step time of ELinear against nn::Linear at the same width.
if(TARGET equivariance AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/equivariance_commutant.cc)
  add_executable(bench_equivariance_commutant ${CMAKE_CURRENT_SOURCE_DIR}/equivariance_commutant.cc)
  target_link_libraries(bench_equivariance_commutant PRIVATE equivariance)
endif()
if(TARGET equivariance AND TARGET nn AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/equivariance_elinear.cc)
  add_executable(bench_equivariance_elinear ${CMAKE_CURRENT_SOURCE_DIR}/equivariance_elinear.cc)
  target_link_libraries(bench_equivariance_elinear PRIVATE equivariance nn OpenMP::OpenMP_CXX)
endif()
