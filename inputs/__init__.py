"""granjet's data files, installed as the package ``granjet.inputs``.

``lammps/`` and ``liggghts/`` hold the deck templates, ``examples/`` the example configs.
This directory stays at the top of the repository; pyproject.toml maps it into the
``granjet`` package (``package-dir``), so wheels and editable installs both carry it and
the code reads it with :mod:`importlib.resources`.
"""
