# Small utilities below every other library (symflow_library() links it into each of them).
symflow_library(common SOURCES atomic_file.cc dist.cc openmp_wait.cc stats.cc)

# dist::MpiSession (common/mpi.h): MPI's implementation of dist::Comm, for the `symflow` program
# and the MPI tests. Optional: -DSYMFLOW_WITH_MPI=OFF builds without it, and `symflow` then runs
# as one process (docs/distributed.md).
if(SYMFLOW_HAVE_MPI)
  add_library(symflow_mpi STATIC mpi.cc)
  target_link_libraries(symflow_mpi PUBLIC common MPI::MPI_C)
  target_compile_definitions(symflow_mpi PUBLIC SYMFLOW_HAVE_MPI=1
                             PRIVATE OMPI_SKIP_MPICXX=1 MPICH_SKIP_MPICXX=1)  # the C API only
endif()
