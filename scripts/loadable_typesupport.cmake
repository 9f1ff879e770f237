# Injected into the interface packages that scripts/bootstrap.sh builds (CMAKE_PROJECT_INCLUDE), so their
# libraries load without LD_LIBRARY_PATH.
#
# A message's typesupport dispatcher (lib<pkg>__rosidl_typesupport_c/cpp.so) dlopen()s the middleware's
# typesupport (lib<pkg>__rosidl_typesupport_fastrtps_c.so, ..._introspection_c.so) by bare file name, which
# the dynamic loader looks up on LD_LIBRARY_PATH only: a process whose LD_LIBRARY_PATH lacks the venv's lib/
# (a ros2 CLI of another environment) fails with "Could not load library ...". Linking those libraries into
# the dispatcher as needed dependencies loads them with it through its RPATH, and dlopen() of a name that is
# already loaded returns the loaded library. The package's CMakeLists.txt stays the upstream one.
cmake_language(DEFER CALL _semexp_link_typesupport_into_dispatchers)

function(_semexp_link_typesupport_into_dispatchers)
  foreach(lang c cpp)
    set(dispatcher "${PROJECT_NAME}__rosidl_typesupport_${lang}")
    if(NOT TARGET ${dispatcher})
      continue()
    endif()
    foreach(kind fastrtps introspection)
      set(library "${PROJECT_NAME}__rosidl_typesupport_${kind}_${lang}")
      if(TARGET ${library})
        target_link_libraries(${dispatcher} PRIVATE ${library})
      endif()
    endforeach()
    # Keep the DT_NEEDED entries although no symbol of them is referenced.
    target_link_options(${dispatcher} PRIVATE "LINKER:--no-as-needed")
  endforeach()
endfunction()
