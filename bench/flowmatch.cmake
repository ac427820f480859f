# flowmatch benchmarks: train-step time of each method relative to the baseline.
if(TARGET flowmatch)
  add_executable(flowmatch_train_step ${CMAKE_CURRENT_LIST_DIR}/flowmatch_train_step.cc)
  target_link_libraries(flowmatch_train_step PRIVATE flowmatch)
endif()
