# Push-T, video output and MuJoCo off-screen rendering tests.
symflow_test(pusht_env_test SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/pusht_env_test.cc LIBS sims
  LABELS sims)
