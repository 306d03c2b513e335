"""The toolkit's version (base layer, so that every layer, the generator's headers included, can name it)."""

__version__ = "0.2.0"
