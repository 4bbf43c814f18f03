"""Entry point of the PyInstaller bundle: the same ``rephoto`` command as the installed package."""
import multiprocessing
import sys

from app.launcher import main

if __name__ == "__main__":
    # the live solve's child process (spawn) is this same executable: it must serve, not open a window
    multiprocessing.freeze_support()
    sys.exit(main())
