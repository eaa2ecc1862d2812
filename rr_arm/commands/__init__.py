"""The ``rr-arm`` commands, one module each; rr_arm.cli lists them and runs the one asked for."""
