# Tests of nn/: optimisers, schedules, EMA, checkpoints; modules and their gradient checks once the
# tape exists; Ceres cross-check of an optimum; the no-allocation training step.
symflow_test(nn_optim_test SOURCES optim_test.cc LIBS nn TIMEOUT 60)
symflow_test(nn_checkpoint_test SOURCES checkpoint_test.cc LIBS nn nlohmann_json::nlohmann_json
             TIMEOUT 60)
if(TARGET autodiff)
  foreach(t module ceres alloc)
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${t}_test.cc)
      symflow_test(nn_${t}_test SOURCES ${t}_test.cc LIBS nn Ceres::ceres TIMEOUT 120)
    endif()
  endforeach()
endif()
