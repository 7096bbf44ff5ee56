"""``python -m experiments``: the main job (see :mod:`experiments.main`)."""
from experiments.main import main

if __name__ == "__main__":
    raise SystemExit(main())
