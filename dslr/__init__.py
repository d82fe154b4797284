"""dslr: Dynamic-to-Static LiDAR scan Reconstruction (Kumar et al., AAAI 2021), trained on SimTown (the U-Net
also on real labelled scans)."""

from scanio.version import __version__ as __version__

# Raised by a fix that changes what the inference returns for the same weights and scan: slameval records it
# with every run that uses a network and recomputes the runs an older revision made
# (docs/results/revisions/).
INFERENCE_REVISION = 3
