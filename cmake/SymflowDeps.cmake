# Imported targets for the Debian packages that ship no usable CMake package.
# (Debian's mujocoConfig.cmake points at a non-existent qhull include folder, so MuJoCo is
#  found by hand too.) Every target is created once, here, and named symflow_dep::<name>.

function(_symflow_import name header_var header lib_names)
  if(TARGET symflow_dep::${name})
    return()
  endif()
  find_path(${header_var} ${header})
  find_library(SYMFLOW_LIB_${name} NAMES ${lib_names})
  if(NOT ${header_var} OR NOT SYMFLOW_LIB_${name})
    message(FATAL_ERROR "symflow: ${name} not found (header ${header}, library ${lib_names}). "
                        "Run scripts/install_deps.sh to install the Debian packages.")
  endif()
  add_library(symflow_dep::${name} UNKNOWN IMPORTED GLOBAL)
  set_target_properties(symflow_dep::${name} PROPERTIES
    IMPORTED_LOCATION ${SYMFLOW_LIB_${name}}
    INTERFACE_INCLUDE_DIRECTORIES ${${header_var}})
endfunction()

# oneDNN: the single-precision GEMM under the engine (dnnl_sgemm).
_symflow_import(dnnl SYMFLOW_DNNL_INC oneapi/dnnl/dnnl.h dnnl)
# SuiteSparseQR and what it needs.
_symflow_import(spqr SYMFLOW_SPQR_INC suitesparse/SuiteSparseQR.hpp spqr)
_symflow_import(cholmod SYMFLOW_CHOLMOD_INC suitesparse/cholmod.h cholmod)
_symflow_import(ssconfig SYMFLOW_SSCONFIG_INC suitesparse/SuiteSparse_config.h suitesparseconfig)
if(NOT TARGET symflow_dep::suitesparse)
  add_library(symflow_dep::suitesparse INTERFACE IMPORTED GLOBAL)
  target_link_libraries(symflow_dep::suitesparse INTERFACE
    symflow_dep::spqr symflow_dep::cholmod symflow_dep::ssconfig)
endif()
# MuJoCo 2.2 and the OSMesa off-screen GL context.
_symflow_import(mujoco SYMFLOW_MUJOCO_INC mujoco/mujoco.h mujoco)
_symflow_import(osmesa SYMFLOW_OSMESA_INC GL/osmesa.h OSMesa)
# Box2D 2.4.
_symflow_import(box2d SYMFLOW_BOX2D_INC box2d/box2d.h box2d)
# cairo (2-D drawing) and giflib (GIF encoding).
_symflow_import(cairo SYMFLOW_CAIRO_INC cairo/cairo.h cairo)
_symflow_import(gif SYMFLOW_GIF_INC gif_lib.h gif)
