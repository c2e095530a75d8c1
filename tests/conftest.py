"""Test-suite settings: property-based tests are derandomised on CI (reproducible runs)."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
