"""The pioneer-bridge robot emulator: a byte-level P2OS robot with kinematics and sonar."""
