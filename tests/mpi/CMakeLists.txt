# The `symflow` program under mpirun (built with MPI only): the sweep over 2 ranks writes the
# serial run's files, a killed rank leaves a resumable sweep, and data-parallel training matches
# one rank. Open MPI's flags: --oversubscribe (2 ranks on fewer cores or slots), and under root
# the two OMPI_ALLOW_RUN_AS_ROOT variables, which the test sets itself.
if(SYMFLOW_HAVE_MPI AND MPIEXEC_EXECUTABLE AND TARGET symflow)
  symflow_test(mpi_test SOURCES mpi_test.cc LIBS common nlohmann_json::nlohmann_json
               TIMEOUT 900 LABELS mpi)
  add_executable(mpi_counter_check counter_check.cc)
  target_link_libraries(mpi_counter_check PRIVATE symflow_mpi)
  target_compile_definitions(mpi_test PRIVATE SYMFLOW_BIN="$<TARGET_FILE:symflow>"
                             SYMFLOW_COUNTER_BIN="$<TARGET_FILE:mpi_counter_check>"
                             SYMFLOW_MPIEXEC="${MPIEXEC_EXECUTABLE}")
  add_dependencies(mpi_test symflow mpi_counter_check)
endif()
