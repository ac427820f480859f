# equivariance: finite groups, representations, irreps, the commutant solver, and (when the
# autodiff and nn libraries exist) the equivariant layers.
set(_eq_sources group.cc representation.cc irreps.cc commutant.cc rep_parser.cc)
set(_eq_public Eigen3::Eigen)
if(TARGET autodiff AND TARGET nn)
  list(APPEND _eq_sources fourier.cc layers.cc)
  list(APPEND _eq_public autodiff nn)
endif()
symflow_library(equivariance SOURCES ${_eq_sources}
  PUBLIC ${_eq_public}
  PRIVATE symflow_dep::suitesparse)
