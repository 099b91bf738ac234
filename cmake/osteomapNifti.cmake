# niftilib (Debian libnifti2-dev). Its own NIFTIConfig.cmake in Debian 12 points at /usr/lib/libznz.so.3.0.0,
# which the package does not ship, so we locate the headers and libraries ourselves and make one target.
if(NOT TARGET osteomap_niftilib)
  find_package(ZLIB REQUIRED)
  find_path(OSTEOMAP_NIFTI_INCLUDE_DIR nifti2_io.h PATH_SUFFIXES nifti REQUIRED)
  find_library(OSTEOMAP_NIFTI2_LIBRARY nifti2 REQUIRED)
  find_library(OSTEOMAP_ZNZ_LIBRARY znz REQUIRED)
  add_library(osteomap_niftilib INTERFACE IMPORTED)
  set_target_properties(osteomap_niftilib PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${OSTEOMAP_NIFTI_INCLUDE_DIR}"
    INTERFACE_LINK_LIBRARIES "${OSTEOMAP_NIFTI2_LIBRARY};${OSTEOMAP_ZNZ_LIBRARY};ZLIB::ZLIB;m")
endif()
# libdeflate (Debian libdeflate-dev), optional: .nii.gz files are inflated by it in one call, 2–3× faster than
# zlib's streaming inflate; without it (or where it cannot, nifti.cpp) zlib reads them.
if(NOT TARGET osteomap_libdeflate)
  find_path(OSTEOMAP_LIBDEFLATE_INCLUDE_DIR libdeflate.h)
  find_library(OSTEOMAP_LIBDEFLATE_LIBRARY deflate)
  if(OSTEOMAP_LIBDEFLATE_INCLUDE_DIR AND OSTEOMAP_LIBDEFLATE_LIBRARY)
    add_library(osteomap_libdeflate INTERFACE IMPORTED)
    set_target_properties(osteomap_libdeflate PROPERTIES
      INTERFACE_INCLUDE_DIRECTORIES "${OSTEOMAP_LIBDEFLATE_INCLUDE_DIR}"
      INTERFACE_LINK_LIBRARIES "${OSTEOMAP_LIBDEFLATE_LIBRARY}")
  endif()
endif()
