"""``replay view``: a local web page for stepping through a run (:mod:`.server`)."""
