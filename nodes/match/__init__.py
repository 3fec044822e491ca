"""Matching: the database projected into the key cameras (``match.project``) and paper
Eq. 1's search for each key frame's unit and frame (``match.find``)."""
