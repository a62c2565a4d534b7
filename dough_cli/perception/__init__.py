"""Perception: the camera model (`camera`), the table plane (`table`) and the depth frame -> dough state
featurisation (`features`)."""
