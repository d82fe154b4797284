"""dslr: Dynamic-to-Static LiDAR scan Reconstruction (Kumar et al., AAAI 2021), trained on SimTown."""

__version__ = "0.1.0"

# Raised by a fix that changes what the inference returns for the same weights and scan: slameval records it
# with every run that uses a network and recomputes the runs an older revision made
# (docs/results/revisions/).
INFERENCE_REVISION = 3
