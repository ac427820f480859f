# Benchmarks of autodiff/: forward + backward of the anchor workloads' networks on the bare tape
# (no optimiser, no batch preparation), to see what the engine itself costs.
if(TARGET autodiff AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/autodiff_step.cc)
  add_executable(bench_autodiff_step ${CMAKE_CURRENT_SOURCE_DIR}/autodiff_step.cc)
  target_link_libraries(bench_autodiff_step PRIVATE autodiff OpenMP::OpenMP_CXX)
endif()
# Google Benchmark micro-benchmarks of the element-wise, attention and c2_linear kernels.
find_package(benchmark QUIET)
if(TARGET autodiff AND benchmark_FOUND AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/autodiff_kernels.cc)
  add_executable(bench_autodiff_kernels ${CMAKE_CURRENT_SOURCE_DIR}/autodiff_kernels.cc)
  target_link_libraries(bench_autodiff_kernels PRIVATE autodiff benchmark::benchmark
                                                       OpenMP::OpenMP_CXX)
endif()
