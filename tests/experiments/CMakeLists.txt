symflow_test(experiments_report_test SOURCES report_test.cc LIBS experiments TIMEOUT 60)
symflow_test(experiments_plot_test SOURCES plot_test.cc LIBS experiments TIMEOUT 60)
symflow_test(experiments_reproduce_smoke_test SOURCES reproduce_smoke_test.cc LIBS experiments
             TIMEOUT 900 LABELS smoke)
