# tests of libs/wall
