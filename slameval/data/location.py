"""Where sequences live: --data DIR, else $SLAMEVAL_DATA, else a per-user cache directory (the rule dslr
shares, in scanio.locations)."""

from scanio.locations import data_root

__all__ = ["data_root"]
