"""Kernels the package's sampler does not use, kept for the benchmarks that time them (``pallas_sarah``)."""
