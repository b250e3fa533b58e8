import sys

from .server import run_remotely

# an FE run goes to the warm solver server when one is up (solver/server.py), else runs here
code = run_remotely(sys.argv[1:])
if code is None:
    from .cli import main

    code = main()
raise SystemExit(code)
