# sims: the simulated tasks. Each part lists its sources in its own file:
#   pusht.cmake  (Push-T on Box2D, 2-D drawing and video output, the MuJoCo off-screen renderer)
#   mobile.cmake (the bimanual mobile manipulator on MuJoCo and its tasks)
# Each appends to SYMFLOW_SIMS_SOURCES and SYMFLOW_SIMS_DEFS.
set(SYMFLOW_SIMS_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/registry.cc)
set(SYMFLOW_SIMS_DEFS "")
include(${CMAKE_CURRENT_SOURCE_DIR}/pusht.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/mobile.cmake OPTIONAL)
symflow_library(sims SOURCES ${SYMFLOW_SIMS_SOURCES}
  PUBLIC symflow_dep::mujoco symflow_dep::box2d
  PRIVATE Eigen3::Eigen symflow_dep::osmesa symflow_dep::cairo symflow_dep::gif OpenMP::OpenMP_CXX)
target_compile_definitions(sims PRIVATE ${SYMFLOW_SIMS_DEFS})
