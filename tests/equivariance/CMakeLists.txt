# Tests of equivariance/: groups, representations, irreps, commutant, layers, basis fingerprints.
symflow_test(equivariance_group_test SOURCES group_test.cc LIBS equivariance TIMEOUT 120)
symflow_test(equivariance_rep_input_test SOURCES rep_input_test.cc LIBS equivariance TIMEOUT 60)
symflow_test(equivariance_commutant_test SOURCES commutant_test.cc LIBS equivariance Ceres::ceres TIMEOUT 120)
if(TARGET nn AND TARGET autodiff)
  symflow_test(equivariance_layers_test SOURCES layers_test.cc LIBS equivariance TIMEOUT 120)
  symflow_test(equivariance_basis_test SOURCES basis_test.cc LIBS equivariance TIMEOUT 60)
endif()
# See equivariance/CMakeLists.txt (a false positive in GCC 12's AVX-512 header).
foreach(t equivariance_group_test equivariance_commutant_test equivariance_layers_test
    equivariance_basis_test)
  if(TARGET ${t} AND SYMFLOW_EQ_WARNING_FIX)
    target_compile_options(${t} PRIVATE ${SYMFLOW_EQ_WARNING_FIX})
  endif()
endforeach()
