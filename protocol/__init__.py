"""Pure, sans-I/O implementation of the Pioneer P2OS/ARCOS robot-link protocol."""
