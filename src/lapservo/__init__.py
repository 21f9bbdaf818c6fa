"""lapservo: visual servoing of an arm-held laparoscope on a deforming liver."""

__version__ = "0.1.0"
