# Tests of nn/: optimisers, schedules, EMA, checkpoints; modules and their gradient checks once the
# tape exists; Ceres cross-check of an optimum; the no-allocation training step.
symflow_test(nn_optim_test SOURCES optim_test.cc LIBS nn TIMEOUT 60)
symflow_test(nn_checkpoint_test SOURCES checkpoint_test.cc LIBS nn nlohmann_json::nlohmann_json
             TIMEOUT 60)
symflow_test(nn_safetensors_hostile_test SOURCES safetensors_hostile_test.cc LIBS nn TIMEOUT 60)
if(TARGET autodiff)
  set(_nn_module_tests module ceres alloc)
  if(SYMFLOW_SANITIZE)
    # alloc_test replaces malloc and friends with counting wrappers around glibc's __libc_*
    # functions: under a sanitizer those wrappers take the place of the sanitizer's own
    # allocator, so ASan no longer sees the heap and LeakSanitizer reports the allocations it
    # missed (20 bytes in 3 allocations before main). The test means nothing there; it runs in
    # the normal build.
    list(REMOVE_ITEM _nn_module_tests alloc)
  endif()
  foreach(t ${_nn_module_tests})
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${t}_test.cc)
      symflow_test(nn_${t}_test SOURCES ${t}_test.cc LIBS nn Ceres::ceres TIMEOUT 120)
    endif()
  endforeach()
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/transformer_test.cc)
    symflow_test(nn_transformer_test SOURCES transformer_test.cc LIBS nn TIMEOUT 60)
  endif()
  if(TARGET nn_ceres_test)
    # Debian's Ceres (a static library) is built for plain x86-64; Eigen code inlined here with
    # -march=native (AVX-512, 64-byte alignment) would disagree with it on the Eigen objects that
    # cross the library boundary (GradientChecker::ProbeResults), so this file is compiled
    # without the wide vector extensions.
    target_compile_options(nn_ceres_test PRIVATE -mno-avx512f -mno-avx2 -mno-avx -mno-fma)
  endif()
endif()
