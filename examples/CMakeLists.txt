# Every examples/<name>.cpp becomes the program <name>.  The examples use CLI11 for their flags
# (Debian: libcli11-dev) and nlohmann-json for JSON output (nlohmann-json3-dev).
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 CONFIG REQUIRED)
file(GLOB _example_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
foreach(src IN LISTS _example_sources)
  get_filename_component(name "${src}" NAME_WE)
  add_executable(${name} "${src}")
  target_link_libraries(${name} PRIVATE metapref::metapref metapref_dev CLI11::CLI11 nlohmann_json::nlohmann_json)
  if(TARGET metapref_human)
    target_link_libraries(${name} PRIVATE metapref_human)
  endif()
endforeach()
