"""What the hostile-input tests ask of the command line: a refusal in one line."""

from __future__ import annotations

from modelgen.cli import main


def one_line_refusal(capsys, argv) -> str:
    """Run ``modelgen argv`` (any path-like items as text) and return its stderr, asserting
    exit status 2, exactly one line and no traceback."""
    status = main([str(a) for a in argv])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, (status, err)
    return err
