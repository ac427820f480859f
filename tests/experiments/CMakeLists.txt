symflow_test(experiments_report_test SOURCES report_test.cc LIBS experiments TIMEOUT 60)
