"""``python -m asapcore.bench``: the solver benchmark, and the renderer's unless ``--no-render``."""
from .solver import main

if __name__ == "__main__":
    raise SystemExit(main())
