# The bimanual mobile manipulator on MuJoCo 2.2 and its tasks (reach, box_lift, cabinet_open,
# can_in_bowl), included by sims/CMakeLists.txt.
list(APPEND SYMFLOW_SIMS_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/mobile/robot.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/mobile/controller.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/mobile/mobile_env.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/mobile/tasks.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/mobile/experts.cc)
list(APPEND SYMFLOW_SIMS_DEFS SYMFLOW_HAVE_MOBILE)
