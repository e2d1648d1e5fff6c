"""Floor 0 of bayeslag: helpers shared by several layers; imports nothing from bayeslag.

``config``: float64 mode and its check; ``toml``: card validation helpers and ``CardError``;
``rootfind``: vmappable 1-D minimisation and crossings; ``registry``: name/path lookup of the
built-in cards; ``jaxtools``: PRNG keys, chunked batches, grids; ``jsonio``: the one JSON
encoder, the one atomic writer and the one provenance writer.

Names here are public to the package (no leading underscore) but not part of the user API.
"""
