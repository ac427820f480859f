# Tests of flowmatch/: data, normalisation and windows always; learning once it is built.
symflow_test(flowmatch_data_test SOURCES data_test.cc LIBS flowmatch TIMEOUT 120)
if(SYMFLOW_FM_HAVE_LEARNING AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/learning_test.cc)
  symflow_test(flowmatch_learning_test SOURCES learning_test.cc LIBS flowmatch TIMEOUT 300)
endif()
if(SYMFLOW_FM_HAVE_LEARNING)
  symflow_test(flowmatch_output_test SOURCES output_test.cc LIBS flowmatch TIMEOUT 120)
endif()
