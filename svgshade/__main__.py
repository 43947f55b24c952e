"""``python -m svgshade``: the command line, leaving the process without the interpreter's teardown.

Why: once torch is imported, the interpreter's teardown (clearing thousands of module dicts,
libtorch's static destructors) takes 0.5-0.9 s after every command on this 2-core machine, about
4 % of a 20 s ``customize``. The command's work is finished and written by then (every output
goes through an atomic writer that has closed its file), so non-daemon threads are joined, the
exit handlers run (multiprocessing joins its workers, logging flushes), stdout and stderr are
flushed, and the process ends with ``os._exit``. ``SVGSHADE_FULL_EXIT=1`` keeps the ordinary exit.
"""

import atexit
import os
import sys
import threading

from .cli import main

code = main()
if os.environ.get("SVGSHADE_FULL_EXIT", "") not in ("", "0"):
    sys.exit(code)
for thread in threading.enumerate():  # the ordinary exit waits for non-daemon threads first
    if thread is not threading.main_thread() and not thread.daemon:
        thread.join()
atexit._run_exitfuncs()  # then runs the exit handlers (CPython's own hook for them)
for stream in (sys.stdout, sys.stderr):
    try:
        stream.flush()
    except (OSError, ValueError):  # a closed or broken pipe: the ordinary exit would lose it too
        pass
os._exit(int(code or 0))
