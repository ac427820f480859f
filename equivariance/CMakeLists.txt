# equivariance: finite groups, representations, irreps, the commutant solver, equivariant layers.
set(_eq_sources group.cc representation.cc irreps.cc commutant.cc rep_parser.cc)
symflow_library(equivariance SOURCES ${_eq_sources}
  PUBLIC Eigen3::Eigen
  PRIVATE symflow_dep::suitesparse)
