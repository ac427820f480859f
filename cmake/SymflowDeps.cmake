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
# HDF5 (the serial C library) for the demonstration datasets. Not through CMake's FindHDF5: it
# probes the h5cc compiler wrapper with a C try_compile, which fails in a project declared
# `project(x CXX)` that calls find_package(symflow). Debian installs hdf5.h and libhdf5.so under
# hdf5/serial/, which hdf5.pc (pkg-config) names; the same sub-folders are searched without it.
if(NOT TARGET symflow_dep::hdf5)
  find_package(PkgConfig QUIET)
  if(PKG_CONFIG_FOUND)
    pkg_check_modules(SYMFLOW_PC_HDF5 QUIET hdf5)
  endif()
  find_path(SYMFLOW_HDF5_INC hdf5.h HINTS ${SYMFLOW_PC_HDF5_INCLUDE_DIRS}
            PATH_SUFFIXES hdf5/serial)
  find_library(SYMFLOW_LIB_hdf5 NAMES hdf5 hdf5_serial HINTS ${SYMFLOW_PC_HDF5_LIBRARY_DIRS}
               PATH_SUFFIXES hdf5/serial)
  if(NOT SYMFLOW_HDF5_INC OR NOT SYMFLOW_LIB_hdf5)
    message(FATAL_ERROR "symflow: HDF5 not found (header hdf5.h, library hdf5). "
                        "Run scripts/install_deps.sh to install the Debian packages (libhdf5-dev).")
  endif()
  add_library(symflow_dep::hdf5 UNKNOWN IMPORTED GLOBAL)
  set_target_properties(symflow_dep::hdf5 PROPERTIES
    IMPORTED_LOCATION ${SYMFLOW_LIB_hdf5}
    INTERFACE_INCLUDE_DIRECTORIES ${SYMFLOW_HDF5_INC})
endif()
