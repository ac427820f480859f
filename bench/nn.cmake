# Benchmarks of nn/: the four flow-matching training-step workloads (W1-W4) and batch-1 inference
# latency, in the output format of the PyTorch anchor so the two compare line by line.
# CLI11 is header-only (Debian's libcli11-dev installs it in the default include path).
if(TARGET nn AND TARGET autodiff AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/fm_workloads.cc)
  add_executable(bench_fm_workloads ${CMAKE_CURRENT_SOURCE_DIR}/fm_workloads.cc)
  target_link_libraries(bench_fm_workloads PRIVATE nn autodiff OpenMP::OpenMP_CXX)
endif()
