"""Command-line front doors: ``python -m pipelines.<command> --help``.

The modules here parse arguments, call the library (``simulate``, ``features``,
``models``) and report; they hold no physics or learning logic of their own.
"""
