"""Matching: the database projected into the key cameras (``match.project``) and paper
Eq. 1's search for each key frame's unit and frame (``match.find``)."""

# node type match.NAME is module NAME; the family's other modules are its helpers
NODE_MODULES = ("find", "project")
