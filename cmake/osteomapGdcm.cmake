# GDCM (Debian libgdcm-dev), the DICOM reader behind io/src/dicom.cpp. Debian's GDCMConfig.cmake
# (/usr/lib/x86_64-linux-gnu/gdcm-3.0) imports the gdcm-tools programs too, which libgdcm-dev does not ship, and
# prints a complaint for each of them; so, as for niftilib, we locate the headers and libraries ourselves and
# make one target. Only osteomap_io (privately) and the tests that write DICOM link it.
if(NOT TARGET osteomap_gdcm)
  find_path(OSTEOMAP_GDCM_INCLUDE_DIR gdcmImageReader.h PATH_SUFFIXES gdcm-3.0 REQUIRED)
  set(_osteomap_gdcm_libs "")
  foreach(lib gdcmMSFF gdcmIOD gdcmDSED gdcmDICT gdcmCommon)
    find_library(OSTEOMAP_${lib}_LIBRARY ${lib} REQUIRED)
    list(APPEND _osteomap_gdcm_libs "${OSTEOMAP_${lib}_LIBRARY}")
  endforeach()
  add_library(osteomap_gdcm INTERFACE IMPORTED)
  set_target_properties(osteomap_gdcm PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${OSTEOMAP_GDCM_INCLUDE_DIR}"
    INTERFACE_LINK_LIBRARIES "${_osteomap_gdcm_libs}")
  unset(_osteomap_gdcm_libs)
endif()
