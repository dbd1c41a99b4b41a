"""``python -m harness.cli ...`` is ``flexarm ...``.

Guarded, and importing nothing above the guard: a spawned worker process re-imports this module as its
``__mp_main__`` (harness/runs/workers.py)."""
if __name__ == "__main__":
    import sys

    from harness.cli.flexarm import main

    sys.exit(main())
