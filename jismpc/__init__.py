"""jismpc: Joint-Level IS-MPC, a whole-body MPC for humanoid walking (Belvedere et al.)."""

__version__ = "0.1.0"
