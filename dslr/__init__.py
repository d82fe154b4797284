"""dslr: Dynamic-to-Static LiDAR scan Reconstruction (Kumar et al., AAAI 2021), trained on SimTown."""

__version__ = "0.1.0"
