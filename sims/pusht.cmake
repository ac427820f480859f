# Push-T on Box2D, 2-D drawing and video output for every task, the MuJoCo off-screen renderer.
find_package(Boost REQUIRED)  # header-only Boost.Geometry (coverage by polygon intersection)
list(APPEND SYMFLOW_SIMS_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/pusht_env.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/pusht_expert.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/pusht_feedback_expert.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/pusht_geometry.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/pusht_render.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/video.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/mujoco_render.cc)
list(APPEND SYMFLOW_SIMS_DEFS SYMFLOW_HAVE_PUSHT)
