# equivariance: finite groups, representations, irreps, the commutant solver, and (when the
# autodiff and nn libraries exist) the equivariant layers.
set(_eq_sources group.cc representation.cc irreps.cc commutant.cc rep_parser.cc rep_json.cc)
set(_eq_public Eigen3::Eigen)
if(TARGET autodiff AND TARGET nn)
  list(APPEND _eq_sources fourier.cc layers.cc basis_fingerprint.cc)
  list(APPEND _eq_public autodiff nn)
endif()
symflow_library(equivariance SOURCES ${_eq_sources}
  PUBLIC ${_eq_public}
  PRIVATE symflow_dep::suitesparse nlohmann_json::nlohmann_json)
# GCC 12's avx512fintrin.h initialises its "undefined" vectors from themselves (__Y = __Y), so
# every Eigen reduction inlined with -march=native on an AVX-512 machine raises a false
# -Wmaybe-uninitialized inside the compiler's own header (GCC bug 105593).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  set(SYMFLOW_EQ_WARNING_FIX -Wno-maybe-uninitialized CACHE INTERNAL "")
  target_compile_options(equivariance PRIVATE ${SYMFLOW_EQ_WARNING_FIX})
endif()
