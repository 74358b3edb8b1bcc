# One test binary per library; each subdirectory is owned by its library.
add_subdirectory(core)
add_subdirectory(net)
add_subdirectory(wall)
add_subdirectory(mesh)
add_subdirectory(pixels)
add_subdirectory(scanout)
