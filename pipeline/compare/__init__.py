"""``secondary compare``: two caches as they render (``caches.py``), its ``--plot``
(``plot.py``), and two reports (``reports.py``, ``--report``).
"""
