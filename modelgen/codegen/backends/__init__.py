"""Code-generation backends, one self-contained folder per target language.

``<name>/config.py`` defines ``BACKEND`` (a :class:`modelgen.codegen.backend.Backend`:
its templates and the files they become, its printer, the comment syntax of its
do-not-edit header), ``<name>/printer.py`` the sympy printer (IR slot symbols as array
reads) and ``<name>/templates/`` the jinja2 templates. Backends are discovered
(:func:`modelgen.codegen.backend.discover`): adding one is adding a folder
(``docs/backends.md``).
"""
