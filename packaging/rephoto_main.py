"""Entry point of the PyInstaller bundle: the same ``rephoto`` command as the installed package."""
import sys

from app.launcher import main

if __name__ == "__main__":
    sys.exit(main())
