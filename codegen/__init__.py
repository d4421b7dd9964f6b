"""Symbolic derivation of the PRPS kinematics and the emitters of its kernels (build-time only)."""
