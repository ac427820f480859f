symflow_test(autodiff_tape_test SOURCES tape_test.cc LIBS symflow::autodiff TIMEOUT 60 LABELS autodiff)
symflow_test(autodiff_gradcheck_test SOURCES gradcheck_test.cc LIBS symflow::autodiff TIMEOUT 120
             LABELS autodiff)
symflow_test(autodiff_ceres_test SOURCES ceres_check_test.cc LIBS symflow::autodiff Ceres::ceres
             TIMEOUT 120 LABELS autodiff)
symflow_test(autodiff_precision_test SOURCES precision_test.cc LIBS symflow::autodiff TIMEOUT 60
             LABELS autodiff)
# libceres is built for the baseline ISA (16-byte Eigen alignment). Eigen objects that cross the
# library boundary (GradientChecker::ProbeResults holds Eigen matrices allocated inside libceres)
# must be freed with the same allocator, so this test is compiled for the baseline ISA too
# (with -march=native, AVX makes Eigen use its own 64-byte aligned allocator).
target_compile_options(autodiff_ceres_test PRIVATE -march=x86-64)
symflow_test(autodiff_act_math_test SOURCES act_math_test.cc LIBS symflow::autodiff TIMEOUT 60
             LABELS autodiff)
# The helper thread of batch-1 inference: 2 threads (label `threads`: ThreadSanitizer too).
symflow_test(autodiff_helper_thread_test SOURCES helper_thread_test.cc LIBS symflow::autodiff
             TIMEOUT 60 LABELS autodiff THREADS "HelperThread.*")
