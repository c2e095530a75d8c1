"""Outputs of a study: PNG figures (:mod:`.figures`), the HTML report (:mod:`.html`),
atomic file writing (:mod:`.atomic`)."""
