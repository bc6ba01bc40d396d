"""The recording process's entry point: `python -m app.recorder FD` (started by app/recorder/process.py)."""

import sys
from multiprocessing.connection import Connection

from app.recorder.process import serve

serve(Connection(int(sys.argv[1])))
