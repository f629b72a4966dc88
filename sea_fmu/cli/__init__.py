"""The ``sea-fmu`` command line: thin commands over the library (:mod:`.app`)."""
