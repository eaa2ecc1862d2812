import os
import signal

os.environ.setdefault("MPLBACKEND", "Agg")

# A shell without job control starts a background job (`pytest &` in a
# script) with Ctrl-C ignored, and every process the tests start would
# inherit that; the tests that stop a command with SIGINT need it at its
# default, which a process started from here then has.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
