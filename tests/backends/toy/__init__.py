"""A toy code-generation backend: the model's IR as plain Python (``math``), one parameter set.

Used by ``tests/test_codegen_backends.py`` to show that a backend is one folder.
"""
