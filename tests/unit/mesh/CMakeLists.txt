# tests of libs/mesh
