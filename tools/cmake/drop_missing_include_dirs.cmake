# Injected with -DCMAKE_PROJECT_TOP_LEVEL_INCLUDES=<this file> when physguide_msgs
# is built against ROS 2 pip wheels (see README, "pip mode").
#
# The message wheels export the Python include directories of the machine they
# were built on (/opt/python/cp311-cp311/...). Those paths do not exist here
# and make CMake's generate step fail. At the end of configure this drops every
# non-existent entry from the INTERFACE_INCLUDE_DIRECTORIES of imported targets.
# A regular ROS 2 install never needs this file.

function(_physguide_collect_targets dir out)
  get_property(_imported DIRECTORY "${dir}" PROPERTY IMPORTED_TARGETS)
  get_property(_subdirs DIRECTORY "${dir}" PROPERTY SUBDIRECTORIES)
  foreach(_sub IN LISTS _subdirs)
    _physguide_collect_targets("${_sub}" _sub_targets)
    list(APPEND _imported ${_sub_targets})
  endforeach()
  set(${out} ${_imported} PARENT_SCOPE)
endfunction()

function(_physguide_drop_missing_include_dirs)
  _physguide_collect_targets("${CMAKE_SOURCE_DIR}" _targets)
  foreach(_t IN LISTS _targets)
    get_target_property(_dirs ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_kept "")
    set(_changed FALSE)
    foreach(_d IN LISTS _dirs)
      if(_d MATCHES "^\\$<" OR EXISTS "${_d}")
        list(APPEND _kept "${_d}")
      else()
        set(_changed TRUE)
      endif()
    endforeach()
    if(_changed)
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL _physguide_drop_missing_include_dirs)
