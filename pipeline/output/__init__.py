"""What a run leaves behind: the cache and report published as a pair (``pair.py``), the
report itself (``report.py``), what the result depends on (``provenance.py``), the
checkpoint a killed run resumes from (``checkpoint.py``), and the signals held back while
the pair is published (``signals.py``).
"""
