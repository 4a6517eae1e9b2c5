"""Geometry: the camera (eq. (6)), the image ellipse (eq. (4)) and the elliptic cone
of host positions it defines through the predicted threat (eqs. (7), (12))."""
