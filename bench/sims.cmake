# Benchmarks of sims/ (plain timed programs). Each part adds its own programs below.
if(TARGET sims)
  # Push-T: env control steps/s next to raw Box2D world steps/s on the same scene.
  add_executable(pusht_steps ${CMAKE_CURRENT_SOURCE_DIR}/pusht_steps.cc)
  target_link_libraries(pusht_steps PRIVATE sims)
endif()
