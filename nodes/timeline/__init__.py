"""Timeline: the shot from the deformed units (``timeline.transition``, paper Eq. 4) and
limited animation (``timeline.on_twos``)."""

# node type timeline.NAME is module NAME; the family's other modules are its helpers
NODE_MODULES = ("on_twos", "transition")
