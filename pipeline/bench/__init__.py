"""``secondary bench``: speed against error. ``run.py`` (the run and its results file),
``cases.py`` (the characters measured), ``full.py`` (the converged reference and the
tolerance table), ``subspace.py`` (one subspace configuration timed and measured),
``measures.py`` (errors and frame times), ``plot.py``.
"""
