# The reverse-mode tensor autodiff engine: tape, ops, GEMM, gradient checking.
symflow_library(autodiff
  SOURCES tape.cc gemm.cc helper_thread.cc ops_linear.cc ops_elementwise.cc ops_shape.cc ops_norm.cc
          ops_attention.cc ops_c2.cc gradcheck.cc
  PUBLIC OpenMP::OpenMP_CXX
  PRIVATE symflow_dep::dnnl)
