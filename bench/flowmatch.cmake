# flowmatch benchmarks: train-step time of each method relative to the baseline.
if(TARGET flowmatch)
  add_executable(flowmatch_train_step ${CMAKE_CURRENT_LIST_DIR}/flowmatch_train_step.cc)
  target_link_libraries(flowmatch_train_step PRIVATE flowmatch)
endif()
# The data-parallel step and its allreduce (run it under mpirun; built with MPI only).
if(TARGET flowmatch AND TARGET symflow_mpi)
  add_executable(dist_train_step ${CMAKE_CURRENT_LIST_DIR}/dist_train_step.cc)
  target_link_libraries(dist_train_step PRIVATE flowmatch symflow_mpi)
endif()
