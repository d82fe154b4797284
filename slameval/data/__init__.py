"""Where a run's scans come from: the source registry (sources: SimTown's reader, then scanio's KITTI,
folder and bag readers), the data root (location) and bird's-eye pictures of scans. SimTown itself is the
top-level package simtown; the modules that moved there from here are aliases warning DeprecationWarning."""
