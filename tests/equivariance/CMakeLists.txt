# Tests of equivariance/: groups, representations, irreps, commutant, layers.
symflow_test(equivariance_group_test SOURCES group_test.cc LIBS equivariance TIMEOUT 120)
symflow_test(equivariance_commutant_test SOURCES commutant_test.cc LIBS equivariance Ceres::ceres TIMEOUT 120)
if(TARGET nn AND TARGET autodiff)
  symflow_test(equivariance_layers_test SOURCES layers_test.cc LIBS equivariance TIMEOUT 120)
endif()
