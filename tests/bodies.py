"""The procedural test body now lives in the package: :mod:`geomark.synth.procedural`.

Kept so that test modules importing ``bodies`` keep working until they
import ``geomark.synth.procedural`` themselves.
"""

from geomark.synth.procedural import Body, make_body

__all__ = ["Body", "make_body"]
