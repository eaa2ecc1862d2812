"""``python -m rr_arm`` runs the command line."""

from rr_arm.cli import console_main

console_main()
