# Mobile-manipulation benchmark: env steps/s per task vs raw mj_step, IK cost; PNG strips.
if(TARGET sims)
  add_executable(sims_mobile_bench ${CMAKE_CURRENT_SOURCE_DIR}/sims_mobile_bench.cc)
  target_link_libraries(sims_mobile_bench PRIVATE sims)
endif()
