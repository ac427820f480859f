# Bimanual mobile manipulator: kinematic / dynamic reflection, controller, tasks and experts.
symflow_test(mobile_robot_test SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/mobile_robot_test.cc LIBS sims
  LABELS sims)
symflow_test(mobile_env_test SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/mobile_env_test.cc LIBS sims
  LABELS sims TIMEOUT 120)
