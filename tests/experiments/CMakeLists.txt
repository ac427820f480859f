symflow_test(experiments_report_test SOURCES report_test.cc LIBS experiments TIMEOUT 60)
symflow_test(experiments_plot_test SOURCES plot_test.cc LIBS experiments TIMEOUT 60)
symflow_test(experiments_statistics_table_test SOURCES statistics_table_test.cc LIBS experiments
             TIMEOUT 60)
symflow_test(experiments_reproduce_smoke_test SOURCES reproduce_smoke_test.cc LIBS experiments
             TIMEOUT 900 LABELS smoke)
# The error paths of every `symflow` sub-command, run as a user runs the program (the binary's
# path comes in as SYMFLOW_BIN).
symflow_test(experiments_cli_errors_test SOURCES cli_errors_test.cc
             LIBS common nlohmann_json::nlohmann_json TIMEOUT 300)
target_compile_definitions(experiments_cli_errors_test PRIVATE
                           SYMFLOW_BIN="$<TARGET_FILE:symflow>")
add_dependencies(experiments_cli_errors_test symflow)
# docs/quickstart.md's step by step, as a user runs it (collect, train --budget quick, eval).
# Labelled smoke: a real training of 10000 steps, like the smoke reproductions (the sanitizer
# phase of .ci/run skips the label).
symflow_test(experiments_quickstart_test SOURCES quickstart_test.cc
             LIBS common nlohmann_json::nlohmann_json TIMEOUT 600 LABELS smoke)
target_compile_definitions(experiments_quickstart_test PRIVATE
                           SYMFLOW_BIN="$<TARGET_FILE:symflow>")
add_dependencies(experiments_quickstart_test symflow)
