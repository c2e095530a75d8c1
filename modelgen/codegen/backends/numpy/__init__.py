"""The NumPy backend (see ``config.py``)."""
