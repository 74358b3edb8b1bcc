# benchmarks, built by make bench
