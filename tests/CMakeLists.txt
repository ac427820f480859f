# One sub-folder of tests per library; each is added once its library exists.
foreach(dir common autodiff nn equivariance flowmatch sims experiments)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt AND TARGET ${dir})
    add_subdirectory(${dir})
  endif()
endforeach()
add_subdirectory(mpi)
