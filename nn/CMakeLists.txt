# nn: modules, initialisers, optimisers, schedules, clipping, EMA, checkpoints (safetensors).
# The optimisers and checkpoints need only autodiff/tensor.h; the modules need the tape (the
# autodiff library), and are built whenever that target exists.
set(_nn_sources optim.cc safetensors.cc checkpoint.cc)
set(_nn_public OpenMP::OpenMP_CXX)
if(TARGET autodiff)
  foreach(src module.cc layers.cc transformer.cc)
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${src})
      list(APPEND _nn_sources ${src})
    endif()
  endforeach()
  list(APPEND _nn_public autodiff)
endif()
symflow_library(nn SOURCES ${_nn_sources} PUBLIC ${_nn_public} PRIVATE nlohmann_json::nlohmann_json)
# sqrt in the fused Adam update vectorises only without errno semantics (this is not
# -ffast-math: IEEE results, NaN and infinity handling are unchanged).
target_compile_options(nn PRIVATE -fno-math-errno)
