# Tests of flowmatch/.
# THREADS: the tests that collect, train or evaluate with 2 threads (label `threads`, run under
# ThreadSanitizer by .ci/run).
symflow_test(flowmatch_data_test SOURCES data_test.cc LIBS flowmatch TIMEOUT 120
             THREADS "Collect.ToyExpertSucceedsAndIsIndependentOfThreads")
symflow_test(flowmatch_dataset_hostile_test SOURCES dataset_hostile_test.cc LIBS flowmatch
             TIMEOUT 60)
symflow_test(flowmatch_config_json_test SOURCES config_json_test.cc LIBS flowmatch TIMEOUT 60)
symflow_test(flowmatch_learning_test SOURCES learning_test.cc LIBS flowmatch TIMEOUT 300
             THREADS "Trainer.ResumedRunEqualsUninterruptedRun:Policy.RecedingHorizon*")
symflow_test(flowmatch_output_test SOURCES output_test.cc LIBS flowmatch TIMEOUT 120)
symflow_test(flowmatch_fingerprint_test SOURCES fingerprint_test.cc LIBS flowmatch TIMEOUT 120)
symflow_test(flowmatch_inputs_test SOURCES inputs_test.cc LIBS flowmatch TIMEOUT 60)
symflow_test(flowmatch_eval_threads_test SOURCES eval_threads_test.cc LIBS flowmatch
             TIMEOUT 300 LABELS threads)
symflow_test(flowmatch_transformer_test SOURCES transformer_test.cc LIBS flowmatch TIMEOUT 120)
# Data-parallel training with the ranks as threads (tests/support/thread_comm.h); the same under
# mpirun is tests/mpi/.
symflow_test(flowmatch_data_parallel_test SOURCES data_parallel_test.cc LIBS flowmatch TIMEOUT 300
             LABELS threads)
# The mirrored-noise twins: a closed-loop equivariance test (2 evaluation threads: tsan too).
symflow_test(flowmatch_twin_eval_test SOURCES twin_eval_test.cc LIBS flowmatch TIMEOUT 120
             LABELS threads)
if(NOT SYMFLOW_SANITIZE)
  # Replaces malloc and operator new with counting wrappers (tests/support/counting_allocator.h),
  # which would take the sanitizer allocator's place; it runs in the normal build only.
  symflow_test(flowmatch_policy_alloc_test SOURCES policy_alloc_test.cc LIBS flowmatch TIMEOUT 60)
endif()
