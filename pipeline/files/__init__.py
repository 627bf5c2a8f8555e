"""Infrastructure every writer and reader shares: the one atomic writer (``atomic.py``), the
one value hasher (``digest.py``), and numbers out of text files (``textparse.py``).
"""
