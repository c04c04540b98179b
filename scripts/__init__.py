"""The command-line scripts, installed as the package ``rsis_gym_scripts`` (pyproject.toml's package-dir).

Each script keeps ``main(argv=None)`` and runs as ``python scripts/<name>.py`` in a checkout; the
console commands of pyproject.toml's ``[project.scripts]`` (``rsis-demo``, ``rsis-evaluate``, …) are
the functions of :mod:`.commands`.
"""
