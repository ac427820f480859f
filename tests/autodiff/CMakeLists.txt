symflow_test(autodiff_tape_test SOURCES tape_test.cc LIBS symflow::autodiff TIMEOUT 60 LABELS autodiff)
symflow_test(autodiff_gradcheck_test SOURCES gradcheck_test.cc LIBS symflow::autodiff TIMEOUT 120
             LABELS autodiff)
