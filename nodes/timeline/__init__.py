"""Timeline: the shot from the deformed units (``timeline.transition``, paper Eq. 4) and
limited animation (``timeline.on_twos``)."""
