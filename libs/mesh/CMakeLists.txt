# libs/mesh
