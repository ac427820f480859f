# Push-T, video output and MuJoCo off-screen rendering tests.
symflow_test(pusht_env_test SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/pusht_env_test.cc LIBS sims
  LABELS sims)
symflow_test(video_test SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/video_test.cc
  LIBS sims symflow_dep::cairo symflow_dep::gif LABELS sims)
symflow_test(video_mujoco_render_test SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/video_mujoco_render_test.cc
  LIBS sims LABELS sims)
symflow_test(pusht_feedback_expert_test
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/pusht_feedback_expert_test.cc LIBS sims LABELS sims)
