"""The C backend (see ``config.py``)."""
