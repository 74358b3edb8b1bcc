# tests that run the programs
